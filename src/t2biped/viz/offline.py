"""A Meshcat window with no server, and the standalone HTML page it writes.

``meshcat.Visualizer.static_html()`` asks the zmq server for the scene, so
exporting a page normally needs a server process and two free ports. The
:class:`OfflineWindow` below takes the server's place inside this process:
it keeps the scene tree exactly as ``meshcat.servers.zmqserver`` does (the
same ``SceneTree``, the same rules for set_object / set_transform /
set_property / set_animation / delete) and renders it into a page that
embeds meshcat's own viewer bundle (three.js included), so the page opens
from disk, offline, in any WebGL browser.

Two deliberate differences from meshcat's ``static_html``:

* Commands are stored as one JSON list of base64 msgpack blobs and replayed
  synchronously, in order. meshcat's page issues one ``fetch(data:...)``
  per command, whose promises may settle in any order.
* The animation is sent last, after every object it animates exists
  (the server's tree walk would send it first: it lives on the root node).
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import os
import re
from functools import lru_cache
from typing import Any

from . import _quiet  # noqa: F401  (first: silences meshcat's import warning)
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

# Imports inside functions are lazy on purpose: meshcat loads only when a scene is built.

#: ``id`` of the ``<script type="application/json">`` holding the commands.
COMMANDS_ELEMENT_ID = "t2biped-commands"


@lru_cache(maxsize=1)
def viewer_bundle() -> str:
    """meshcat's ``main.min.js`` (the viewer and three.js), read once."""
    import meshcat

    path = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist", "main.min.js")
    with open(path, encoding="utf-8") as fh:
        return fh.read()


class OfflineWindow:
    """Stands in for ``meshcat.visualizer.ViewerWindow``: no server, no ports.

    Use through :func:`offline_visualizer`. ``Visualizer.static_html()``
    then returns the standalone page.
    """

    web_url: str | None = None

    def __init__(self, title: str = "t2biped replay", legend_html: str = "") -> None:
        self.tree = SceneTree()
        self.title = title
        self.legend_html = legend_html

    # -- the ViewerWindow interface used by meshcat.Visualizer --------------
    def send(self, command: Any) -> None:
        """Apply one meshcat command to the scene tree (as the zmq server does)."""
        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            # The server appends every set_property; keeping only the last
            # value of each property gives the same scene in a smaller page
            # (and a page that does not grow each time a replay is redrawn).
            node = find_node(self.tree, path)
            node.properties = [p for p in node.properties
                               if umsgpack.unpackb(p)["property"] != data["property"]] + [packed]
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:  # pragma: no cover - meshcat 0.3.2 has no other scene command
            raise ValueError(f"offline window cannot handle meshcat command {kind!r}")

    def get_scene(self) -> str:
        """The standalone HTML page of the current scene."""
        return standalone_html(self.commands(), title=self.title, legend_html=self.legend_html)

    def get_image(self) -> Any:
        raise RuntimeError("an offline Meshcat window has no browser to capture an image from; "
                           "export the page and use t2biped.viz.browser.screenshot")

    def open(self) -> "OfflineWindow":
        raise RuntimeError("an offline Meshcat window has no URL; write its static_html() to a file")

    def wait(self) -> str:
        return "ok"

    def close(self) -> None:
        """Nothing to shut down."""

    # -- our additions --------------------------------------------------------
    def commands(self) -> list[bytes]:
        """msgpack blobs that rebuild the scene, animation last."""
        scene: list[bytes] = []
        animations: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                scene.append(node.object)
            scene.extend(node.properties)
            if node.transform is not None:
                scene.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return scene + animations

    def __repr__(self) -> str:
        return "<t2biped OfflineWindow (no server)>"


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #t2biped-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 9px;
    background: rgba(255, 255, 255, 0.82); border-radius: 4px; color: #222;
    font: 12px/1.45 sans-serif; pointer-events: none; }}
  #t2biped-legend .sw {{ display: inline-block; width: 10px; height: 10px;
    margin-right: 5px; border: 1px solid #555; vertical-align: -1px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{legend}
<script>
{bundle}
</script>
<script type="application/json" id="{element_id}">{commands}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  // Replay the embedded commands synchronously and in order.
  var blobs = JSON.parse(document.getElementById("{element_id}").textContent);
  for (var i = 0; i < blobs.length; i++) {{
    var bin = atob(blobs[i]);
    var bytes = new Uint8Array(bin.length);
    for (var j = 0; j < bin.length; j++) bytes[j] = bin.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
}})();
</script>
</body>
</html>
"""


def standalone_html(commands: list[bytes], title: str = "t2biped replay", legend_html: str = "") -> str:
    """A self-contained page: meshcat's viewer bundle plus the commands."""
    blobs = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    legend = f'<div id="t2biped-legend">{legend_html}</div>' if legend_html else ""
    return _PAGE.format(title=html_lib.escape(title), legend=legend, bundle=viewer_bundle(),
                        element_id=COMMANDS_ELEMENT_ID, commands=blobs)


_MESHCAT_FETCH = re.compile(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)')
_OUR_BLOBS = re.compile(r'<script type="application/json" id="' + COMMANDS_ELEMENT_ID + r'">(.*?)</script>',
                        re.S)


def embedded_commands(page: str) -> list[dict[str, Any]]:
    """Decode the Meshcat commands embedded in a page.

    Reads pages written by :func:`standalone_html` and meshcat's own
    ``static_html`` (one ``fetch("data:...;base64,...")`` per command).
    """
    match = _OUR_BLOBS.search(page)
    blobs = json.loads(match.group(1)) if match else _MESHCAT_FETCH.findall(page)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]
