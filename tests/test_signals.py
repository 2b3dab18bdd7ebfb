"""Signals and dying processes (issue 23): SIGINT during the console
script's first import (defect 15), and pool workers that do not outlive a
main process killed with SIGKILL.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from t2biped.experiments.watchdog import EXIT_ORPHANED, alive, watch_parent

SRC = Path(__file__).resolve().parents[1] / "src"

#: sitecustomize of a child interpreter: the first import of t2biped.cli
#: announces itself and takes 20 s, so that a SIGINT lands inside it.
SLOW_CLI = textwrap.dedent("""
    import sys, time
    class SlowCli:
        def find_spec(self, name, path=None, target=None):
            if name == "t2biped.cli":
                sys.meta_path.remove(self)
                print("importing t2biped.cli", file=sys.stderr, flush=True)
                time.sleep(20)
    sys.meta_path.insert(0, SlowCli())
""")


def _entry_points() -> list[tuple[str, list[str]]]:
    out = [("python -m t2biped", [sys.executable, "-m", "t2biped"])]
    script = Path(sys.executable).with_name("t2biped")
    if script.is_file() and "t2biped.console" in script.read_text(errors="replace"):
        out.append(("console script", [str(script)]))
    return out


def test_the_console_script_is_the_interruptible_wrapper():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "t2biped"]
    assert ep.value == "t2biped.console:main"


@pytest.mark.parametrize("name, command", _entry_points(), ids=lambda v: v if isinstance(v, str) else "")
def test_sigint_during_the_first_import_is_one_line_and_130(tmp_path, name, command):
    (tmp_path / "sitecustomize.py").write_text(SLOW_CLI)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(SRC)]), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([*command, "info"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline() == "importing t2biped.cli\n"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.strip() == "t2biped: interrupted by SIGINT"
    assert stdout == ""


# --------------------------------------------------------------------------
# the watchdog
# --------------------------------------------------------------------------

WATCHER = textwrap.dedent("""
    import sys, time
    from t2biped.experiments.watchdog import watch_parent
    assert watch_parent(int(sys.argv[1]), interval=0.05)
    print("watching", flush=True)
    time.sleep(30)
""")


def test_a_watched_process_exits_within_a_second_of_its_main_process_dying():
    env = dict(os.environ, PYTHONPATH=str(SRC))
    main = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    watcher = subprocess.Popen([sys.executable, "-c", WATCHER, str(main.pid)], env=env,
                               stdout=subprocess.PIPE, text=True)
    try:
        assert watcher.stdout.readline() == "watching\n"
        time.sleep(0.2)
        assert watcher.poll() is None  # the main process lives: the watcher too
        main.kill()
        main.wait()  # reaped: gone from /proc
        t0 = time.monotonic()
        assert watcher.wait(timeout=5) == EXIT_ORPHANED
        assert time.monotonic() - t0 < 1.0
    finally:
        for p in (main, watcher):
            if p.poll() is None:
                p.kill()
                p.wait()


def test_a_zombie_or_a_reused_pid_counts_as_dead():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 10
    while alive(child.pid, None, os.getpid()) and time.monotonic() < deadline:
        time.sleep(0.02)  # exits, not reaped: a zombie
    if Path("/proc").is_dir():
        assert Path(f"/proc/{child.pid}").exists()  # still a zombie, and counted dead
    assert not alive(child.pid, None, os.getpid())
    child.wait()
    assert alive(os.getpid(), None, os.getppid())
    if Path("/proc").is_dir():
        assert not alive(os.getpid(), "not-my-start-time", os.getppid())


def test_watching_oneself_or_nothing_starts_no_thread():
    assert watch_parent(None) is False
    assert watch_parent(os.getpid()) is False


# --------------------------------------------------------------------------
# pool workers after SIGKILL of the main process
# --------------------------------------------------------------------------

def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat[stat.rindex(")") + 2:].split()[1]) == pid:
                out.append(int(entry))
    return out


def _running(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] not in "ZX"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="lists processes through /proc")
def test_loky_workers_exit_within_seconds_of_sigkill_of_the_main_process(tmp_path):
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1", T2BIPED_TEST_CHUNK_DELAY_S="0.3")
    proc = subprocess.Popen([sys.executable, "-m", "t2biped", "table3", "--seeds", "4", "--presets", "paper",
                             "--readings", "model", "--no-progress", "--jobs", "2", "--out", str(out)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the pool is up once a chunk is stored
            assert proc.poll() is None
            try:
                db = sqlite3.connect(f"file:{out / 'results.sqlite'}?mode=ro", uri=True)
                rows = db.execute("SELECT count(*) FROM runs").fetchone()[0]
                db.close()
            except sqlite3.Error:
                rows = 0
            if rows:
                break
            time.sleep(0.05)
        workers = _children(proc.pid)
        assert len(workers) >= 2  # two loky workers (and the resource trackers)
        proc.kill()
        proc.wait()
        t0 = time.monotonic()
        while any(_running(w) for w in workers) and time.monotonic() - t0 < 10:
            time.sleep(0.1)
        assert [w for w in workers if _running(w)] == [], "workers outlived their main process"
        assert time.monotonic() - t0 < 5
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in workers:
            if _running(w):
                os.kill(w, signal.SIGKILL)
