"""The Meshcat server process of ``t2biped replay`` (``python -m t2biped.viz._server``).

meshcat's own ``meshcat.servers.zmqserver`` is used as is, with two
changes that meshcat 0.3.2 cannot be asked for on its command line:

* ``--host``/``--port``: its web server listens on a port we choose, and
  only on ``host`` (meshcat listens on every interface; a replay has no
  business being reachable from the network by default).
* It exits when its stdin reaches end of file, i.e. when the process that
  started it dies, however it dies: no server is left behind after a
  crash or a ``kill -9`` of the parent.

Prints ``zmq_url=...`` and ``web_url=...`` on stdout, as meshcat's does.
"""

from __future__ import annotations

import argparse
import os
import sys

from . import _quiet  # noqa: F401  (first: silences meshcat's import warning)
from meshcat.servers.zmqserver import ZMQWebSocketBridge
from tornado.ioloop import IOLoop


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's bridge, with its web server bound to ``self.host`` only."""

    def make_app(self):  # type: ignore[no-untyped-def]
        app = super().make_app()
        listen = app.listen
        host = self.host

        def listen_on_host(port, address=None, **kwargs):  # type: ignore[no-untyped-def]
            return listen(port, address=host, **kwargs)

        app.listen = listen_on_host
        return app


def _watch_stdin(loop: IOLoop) -> None:
    fd = sys.stdin.fileno()

    def on_read(fd: int, events: int) -> None:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            chunk = b""
        if not chunk:
            loop.remove_handler(fd)
            loop.stop()

    loop.add_handler(fd, on_read, IOLoop.READ)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=None,
                        help="web port (default: the first free one from 7000, as meshcat does)")
    args = parser.parse_args(argv)
    bridge = LoopbackBridge(host=args.host, port=args.port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    _watch_stdin(bridge.ioloop)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
