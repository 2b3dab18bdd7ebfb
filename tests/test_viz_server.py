"""Meshcat replay, server mode: serves on loopback, reports a taken port at once,
and leaves no process behind (API and command line)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from t2biped.records.run_files import save_run
from t2biped.viz import PortInUseError, ReplayError, embedded_commands, replay
from t2biped.viz.demo import demo_record
from t2biped.viz.server import launch_server

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def server_pids(port: int | None = None) -> list[int]:
    """Replay server processes (optionally only the one on ``port``)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            args = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"t2biped.viz._server" in args and (port is None or str(port).encode() in args):
            pids.append(int(entry.name))
    return pids


def children_servers() -> list[int]:
    """Replay servers whose parent is this test process."""
    mine = []
    for pid in server_pids():
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid():
            mine.append(pid)
    return mine


def listening_addresses(port: int) -> set[str]:
    """Local addresses in LISTEN state on ``port``, from /proc/net/tcp (IPv4) and tcp6."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, _, hexport = local.partition(":")
            if state == "0A" and int(hexport, 16) == port:
                found.add(address)
    return found


def get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=10) as response:
        assert response.status == 200
        return response.read()


@pytest.fixture(scope="module")
def record():
    return demo_record(41, 0.025, drift=0.01)


def test_server_serves_on_loopback_and_shuts_down(record):
    port = free_port()
    vis = replay(record, port=port)
    proc = vis.window.server_proc
    try:
        assert vis.url() == f"http://127.0.0.1:{port}/static/"
        assert b"MeshCat" in get(vis.url())
        assert len(get(vis.url() + "main.min.js")) > 500_000
        # Loopback only: 127.0.0.1 is 0100007F in /proc/net/tcp.
        assert listening_addresses(port) == {"0100007F"}
        # The server holds the scene a browser will get, animation included.
        commands = embedded_commands(vis.static_html())
        (animation,) = [c for c in commands if c["type"] == "set_animation"]
        assert len(animation["animations"]) == 18
        assert children_servers() == [proc.pid]
    finally:
        vis.close()
    assert proc.poll() is not None
    assert not Path(f"/proc/{proc.pid}").exists()  # reaped, not a zombie
    assert children_servers() == []
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    vis.close()  # idempotent


def test_port_in_use_is_reported_not_hung(record):
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        start = time.monotonic()
        with pytest.raises(PortInUseError, match=f"port {port} on 127.0.0.1 is already in use"):
            replay(record, port=port)
        # Should another process take the port after the check, the server's
        # own failure is recognized too.
        with pytest.raises(PortInUseError, match=f"port {port}"):
            launch_server(port=port, timeout=20)
        assert time.monotonic() - start < 15
    assert children_servers() == []


def test_a_dead_server_is_an_error_not_a_hang(record):
    vis = replay(record, port=free_port())
    try:
        vis.window.server_proc.kill()
        vis.window.server_proc.wait()
        with pytest.raises(ReplayError, match="not running"):
            vis["/t2biped"].set_property("visible", False)
    finally:
        vis.close()
    assert children_servers() == []


def test_cli_serves_until_ctrl_c(tmp_path):
    run_file = save_run(demo_record(41, 0.025), tmp_path / "run.npz")
    port = free_port()
    cli = subprocess.Popen([sys.executable, "-m", "t2biped.viz", str(run_file), "--port", str(port),
                            "--speed", "0.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        deadline = time.monotonic() + 30
        while url is None and time.monotonic() < deadline:
            line = cli.stdout.readline()
            if not line:
                break
            if "serving the replay at" in line:
                url = line.rsplit(" ", 1)[1].strip()
        assert url == f"http://127.0.0.1:{port}/static/", cli.stderr.read() if cli.poll() is not None else url
        assert b"MeshCat" in get(url)
        (server,) = server_pids(port)
        cli.send_signal(signal.SIGINT)
        assert cli.wait(timeout=15) == 0
        assert "Traceback" not in cli.stderr.read()
        deadline = time.monotonic() + 5
        while Path(f"/proc/{server}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)  # the server is reaped by the CLI before it exits
        assert server_pids(port) == []
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.wait()


def test_cli_serve_for_returns_and_stops_the_server(tmp_path, capsys):
    from t2biped.viz.cli import main

    run_file = save_run(demo_record(41, 0.025), tmp_path / "run.npz")
    port = free_port()
    assert main([str(run_file), "--port", str(port), "--serve-for", "0.2"]) == 0
    assert f"http://127.0.0.1:{port}/static/" in capsys.readouterr().out
    assert children_servers() == []
