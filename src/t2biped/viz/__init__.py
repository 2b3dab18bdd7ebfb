"""Meshcat replay of saved runs: the true and the estimated gait side by side.

For notebooks and scripts::

    from t2biped.viz import replay, export_html
    vis = replay("runs/run1.npz")          # a server on 127.0.0.1; vis.url()
    vis.close()                            # stops the server
    export_html("runs/run1.npz", "run1.html")   # standalone page, no server

What is drawn (see :mod:`t2biped.viz.scene`): the true robot (opaque blue,
the trunk-rooted URDF placed from the stance foot), the estimated robot
(the same model, an orange wireframe), the ground and the stance sole
outline, the true ZMP (green pin) and the believed ZMP (red pin), the true
trunk centroid (black) and the fuzzy controller's reference for it
(magenta), animated one frame per sample at ``speed / dt`` frames per
second with Meshcat's play / pause / time controls.

The command line is :func:`add_replay_parser` / :func:`replay_main`
(``t2biped replay``), also runnable as ``python -m t2biped.viz``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Light at import: the main CLI registers `replay` through add_replay_parser
# without paying for meshcat, IPython and zmq; the rest loads on first use.
from .cli import add_replay_parser, replay_main
from .errors import PortInUseError, ReplayError

#: Public name -> submodule that defines it (loaded on first access).
_LAZY = {
    "replay": "api", "compare": "api", "export_html": "api", "render_html": "api",
    "offline_visualizer": "api", "close": "api", "DEFAULT_OFFSET": "api",
    "start_visualizer": "server", "ServerWindow": "server",
    "load_record": "record", "prepare_runs": "record", "ReplayRun": "record",
    "embedded_commands": "offline", "OfflineWindow": "offline",
    "build_scene": "scene", "SceneLayout": "scene",
    "screenshot": "browser", "find_chromium": "browser",
    "demo_record": "demo",
}

__all__ = sorted([*_LAZY, "add_replay_parser", "replay_main", "ReplayError", "PortInUseError"])


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 't2biped.viz' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs
    from .api import DEFAULT_OFFSET, close, compare, export_html, offline_visualizer, render_html, replay
    from .browser import find_chromium, screenshot
    from .demo import demo_record
    from .offline import OfflineWindow, embedded_commands
    from .record import ReplayRun, load_record, prepare_runs
    from .scene import SceneLayout, build_scene
    from .server import ServerWindow, start_visualizer
