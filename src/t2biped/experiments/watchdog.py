"""Worker processes do not outlive the process that started them.

A loky or Dask LocalCluster worker whose main process is killed
(``kill -9``, the OOM killer) would otherwise stay alive and idle for
minutes (loky's idle timeout is 300 s), holding memory and the output
pipes of the shell that started the grid. :func:`watch_parent` starts,
once per process, a daemon thread that checks every
:data:`POLL_INTERVAL_S` seconds whether the main process still exists and
ends the worker with :func:`os._exit` when it does not.

"Still exists" is decided by the main process's identity, not its PID
alone: its start time (``/proc/PID/stat`` field 22) is recorded the first
time, so a PID reused by another process counts as dead, and a zombie
(killed, not yet reaped by its parent) counts as dead too. Without
``/proc`` (macOS), ``os.kill(pid, 0)`` and ``os.getppid()`` decide.

Only local workers are watched (loky, ``--dask-local``): the workers of a
remote ``--scheduler`` belong to their cluster, not to this process.
"""

from __future__ import annotations

import os
import threading
from typing import Any, Callable

__all__ = ["watch_parent", "Watched", "POLL_INTERVAL_S", "EXIT_ORPHANED"]

#: Seconds between two checks of the main process.
POLL_INTERVAL_S = 1.0
#: Exit status of a worker that ended because its main process died.
EXIT_ORPHANED = 70

_lock = threading.Lock()
_watching: set[int] = set()


def _proc_stat(pid: int) -> tuple[str, str] | None:
    """``(state, start time)`` of process ``pid`` from /proc, None if it
    has no entry; raises OSError where /proc is not available."""
    try:
        text = open(f"/proc/{pid}/stat", "rb").read().decode("ascii", "replace")
    except FileNotFoundError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    return fields[0], fields[19]


def _identity(pid: int) -> str | None:
    try:
        stat = _proc_stat(pid)
    except OSError:
        return None
    return None if stat is None else stat[1]


def alive(pid: int, start: str | None, parent: int) -> bool:
    """Whether process ``pid`` (started at ``start``, /proc clock ticks, or
    None if unknown) still runs; ``parent``: this process's parent PID at
    the start (a change means it was re-parented)."""
    try:
        stat = _proc_stat(pid)
    except OSError:
        stat = "unknown"  # type: ignore[assignment]
    if stat is None:
        return False
    if stat != "unknown":
        state, started = stat  # type: ignore[misc]
        return state not in ("Z", "X", "x") and (start is None or started == start)
    if parent == pid and os.getppid() != pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - someone else's process of that PID
        return False
    return True


def watch_parent(pid: int | None, interval: float = POLL_INTERVAL_S) -> bool:
    """Start the watchdog of process ``pid`` in this process (once per
    ``pid``); True if a thread was started. None or this process's own PID
    (the serial backend): nothing to watch."""
    if pid is None or pid == os.getpid():
        return False
    with _lock:
        if pid in _watching:
            return False
        _watching.add(pid)
    start, parent = _identity(pid), os.getppid()

    def loop() -> None:
        event = threading.Event()
        while not event.wait(interval):
            if not alive(pid, start, parent):
                os._exit(EXIT_ORPHANED)

    threading.Thread(target=loop, name=f"t2biped-watch-{pid}", daemon=True).start()
    return True


class Watched:
    """``func`` that first starts the watchdog of process ``pid`` in the
    process that calls it (a pool worker). Picklable when ``func`` is."""

    def __init__(self, func: Callable[..., Any], pid: int) -> None:
        self.func = func
        self.pid = pid

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        watch_parent(self.pid)
        return self.func(*args, **kwargs)

    def __repr__(self) -> str:
        return f"Watched({self.func!r}, pid={self.pid})"
