"""A Meshcat server on loopback that starts, reports and stops reliably.

``meshcat.Visualizer()`` in meshcat 0.3.2 starts its server with no way to
choose the web port, listens on every interface, waits for the server's
first line with no timeout, talks to it over a zmq REQ socket with no
timeout (a dead server hangs the caller forever), and has a ``close()``
that fails (``ViewerWindow`` has no ``close``). :class:`ServerWindow`
replaces that window: it starts :mod:`t2biped.viz._server`, checks the
port first, gives every exchange a timeout, and shuts the process down.
"""

from __future__ import annotations

import atexit
import errno
import os
import selectors
import socket
import subprocess
import sys
import tempfile
import time
import weakref
from pathlib import Path

from . import _quiet  # noqa: F401  (first: silences meshcat's import warning)
import meshcat
import zmq
from meshcat.visualizer import ViewerWindow

from .errors import PortInUseError, ReplayError

DEFAULT_HOST = "127.0.0.1"
#: Seconds allowed for the server to start, and for each zmq exchange.
DEFAULT_TIMEOUT = 20.0


def _in_use_message(host: str, port: int) -> str:
    return (f"port {port} on {host} is already in use (another Meshcat server or program "
            "holds it); choose another port, or give none to take the first free one from 7000")


def check_port(host: str, port: int) -> None:
    """Raise :class:`PortInUseError` if ``host:port`` cannot be bound now.

    SO_REUSEADDR as tornado sets it, so that a port left in TIME_WAIT by a
    previous server counts as free, as it is for the server itself.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ReplayError(f"port must be an integer in 1..65535, got {port!r}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(_in_use_message(host, port)) from None
            raise ReplayError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def _server_env() -> dict[str, str]:
    # The child must import the same t2biped as this process, installed or not.
    env = dict(os.environ)
    package_root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = package_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _stop(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """End the server: EOF on its stdin, then SIGTERM, then SIGKILL; always reap it."""
    if proc.poll() is None:
        try:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=min(1.0, timeout))
        except (subprocess.TimeoutExpired, OSError):
            pass
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for stream in (proc.stdin, proc.stdout):
        if stream is not None:
            try:
                stream.close()
            except OSError:
                pass


def launch_server(host: str = DEFAULT_HOST, port: int | None = None,
                  timeout: float = DEFAULT_TIMEOUT) -> tuple[subprocess.Popen, str, str]:
    """Start the server process; return ``(process, zmq_url, web_url)``.

    Raises :class:`PortInUseError` when the web port is taken (found by the
    server itself, should another process grab it after :func:`check_port`),
    :class:`ReplayError` when the server fails or is silent for ``timeout`` s.
    """
    cmd = [sys.executable, "-u", "-m", "t2biped.viz._server", "--host", host]
    if port is not None:
        cmd += ["--port", str(port)]
    errors = tempfile.TemporaryFile()
    # A new session: Ctrl-C in the terminal reaches only the parent, which
    # then shuts the server down itself (see ServerWindow.close).
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=errors,
                            env=_server_env(), start_new_session=True)
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        buffer = b""
        while len(urls) < 2:
            left = deadline - time.monotonic()
            if left <= 0 or not sel.select(timeout=left):
                _stop(proc)
                raise ReplayError(f"the Meshcat server did not start within {timeout:g} s")
            chunk = os.read(proc.stdout.fileno(), 4096)
            if not chunk:
                break
            buffer += chunk
            *lines, rest = buffer.split(b"\n")
            buffer = rest
            for line in lines:
                key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    urls[key] = value
    if len(urls) < 2:
        _stop(proc)
        errors.seek(0)
        text = errors.read().decode("utf-8", "replace")
        errors.close()
        if "Address already in use" in text or "EADDRINUSE" in text:
            raise PortInUseError(_in_use_message(host, port if port is not None else 7000))
        last = text.strip().splitlines()[-1] if text.strip() else "no output"
        raise ReplayError(f"the Meshcat server exited before it was ready (status {proc.returncode}): {last}")
    errors.close()  # the server keeps its own handle; we no longer read it
    return proc, urls["zmq_url"], urls["web_url"]


class ServerWindow(ViewerWindow):
    """A ``ViewerWindow`` on a server we start on ``host`` (loopback by default).

    Every zmq exchange times out after ``timeout`` s with a
    :class:`ReplayError` instead of hanging; :meth:`close` stops the server
    (also called at interpreter exit, and by ``Visualizer.close()``).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int | None = None,
                 timeout: float = DEFAULT_TIMEOUT) -> None:
        # ViewerWindow.__init__ is not called on purpose: it would start
        # meshcat's own server (see the module docstring).
        if port is not None:
            check_port(host, port)
        self.timeout = float(timeout)
        self.server_proc, self.zmq_url, self.web_url = launch_server(host, port, timeout)
        self.host = host
        self.zmq_socket = None
        self.connect_zmq()
        # A weak reference: the exit hook must not keep the window alive.
        ref = weakref.ref(self)
        atexit.register(lambda: ref() is not None and ref().close())  # type: ignore[union-attr]

    def connect_zmq(self) -> None:
        sock = self.context.socket(zmq.REQ)
        ms = int(self.timeout * 1000)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, ms)
        sock.setsockopt(zmq.SNDTIMEO, ms)
        sock.connect(self.zmq_url)
        self.zmq_socket = sock

    def _exchange(self, method, *args):  # type: ignore[no-untyped-def]
        if not self.alive:
            raise ReplayError("the Meshcat server is not running (it was closed or it died)")
        try:
            return method(*args)
        except zmq.Again:
            # A REQ socket that missed its reply is stuck; start a fresh one.
            self.zmq_socket.close(linger=0)
            self.connect_zmq()
            raise ReplayError(f"the Meshcat server did not answer within {self.timeout:g} s") from None

    def send(self, command) -> None:  # type: ignore[no-untyped-def]
        self._exchange(super().send, command)

    def get_scene(self) -> str:
        return self._exchange(super().get_scene)

    def request_web_url(self) -> str:
        return self._exchange(super().request_web_url)

    def get_image(self):  # type: ignore[no-untyped-def]
        # meshcat's capture waits for a browser; with our timeout it fails
        # cleanly instead of hanging when none is connected.
        return self._exchange(super().get_image)

    @property
    def alive(self) -> bool:
        proc = getattr(self, "server_proc", None)
        return proc is not None and proc.poll() is None

    def close(self) -> None:
        """Stop the server and release its ports (idempotent)."""
        sock, self.zmq_socket = getattr(self, "zmq_socket", None), None
        if sock is not None:
            sock.close(linger=0)
        proc = getattr(self, "server_proc", None)
        if proc is not None:
            _stop(proc)

    def __repr__(self) -> str:
        state = "running" if self.alive else "stopped"
        return f"<t2biped ServerWindow {self.web_url} ({state})>"


def start_visualizer(port: int | None = None, host: str = DEFAULT_HOST,
                     timeout: float = DEFAULT_TIMEOUT) -> meshcat.Visualizer:
    """A ``meshcat.Visualizer`` on a fresh server at ``http://host:port/static/``.

    ``port=None`` takes the first free port from 7000 (meshcat's rule).
    Stop it with ``vis.close()`` (or :func:`t2biped.viz.close`).
    """
    return meshcat.Visualizer(window=ServerWindow(host=host, port=port, timeout=timeout))
