"""How the results store fails, and says so: its error classes, the check of a store path, the
diagnosis of an SQLite error (disk full, locked by whom, read-only, I/O error) and the
validation of a stored row. :mod:`t2biped.experiments.store` uses them.
"""

from __future__ import annotations

import os
import sqlite3
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import T2BipedError
from .summary import SUMMARY_KEYS

__all__ = ["StoreError", "StoreUnavailable", "StoreTarget", "check_store_path", "DEFAULT_STORE_NAME",
           "BUSY_TIMEOUT_S", "EXIT_TEMPFAIL", "EXIT_USAGE"]

#: File name of the store in an experiment's ``--out`` folder.
DEFAULT_STORE_NAME = "results.sqlite"
#: Seconds a write waits for another process's transaction on the same store
#: (default of ``--store-timeout``).
BUSY_TIMEOUT_S = 30.0
#: Exit status of a retryable store fault (``EX_TEMPFAIL`` of sysexits.h).
EXIT_TEMPFAIL = 75
#: Exit status of a store fault the user must fix (read-only, damaged).
EXIT_USAGE = 2


class StoreError(T2BipedError, ValueError):
    """The file is not a usable t2biped results store (the message names
    the file, and the row when one is damaged); a user's mistake, exit 2."""

    exit_status = EXIT_USAGE


class StoreUnavailable(StoreError):
    """The store is ours but cannot be written now.

    ``cause``: what happened, in words (``"disk full"``, ``"locked by PID
    123"``, ``"read-only"``, ``"I/O error"``...); ``retryable``: whether the
    same write may succeed later (then ``exit_status`` is 75, EX_TEMPFAIL,
    else 2); ``grid``: the partial :class:`~.runs.GridResult` when a grid
    was stopped by it (set by :func:`~.runner.run_grid`).
    """

    def __init__(self, message: str, *, cause: str, retryable: bool) -> None:
        super().__init__(message)
        self.cause = cause
        self.retryable = retryable
        self.exit_status = EXIT_TEMPFAIL if retryable else EXIT_USAGE
        self.grid: Any = None


@dataclass(frozen=True)
class StoreTarget:
    """A store path with its lock timeout ``timeout`` (s), what the CLI
    hands the experiments (``--store``, ``--store-timeout``)."""

    path: Path
    timeout: float = BUSY_TIMEOUT_S

    def __fspath__(self) -> str:
        return os.fspath(self.path)


def check_store_path(path: str | os.PathLike[str], what: str = "results store") -> Path:
    """``path`` as a Path if it can be a store file: absent, or a regular
    file (a folder, a device node such as ``/dev/null``, a FIFO or a socket
    is refused with :class:`StoreError` naming ``what``)."""
    p = Path(os.fspath(path))
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return p
    except OSError as exc:
        raise StoreError(f"{what} {p}: cannot read it ({exc.strerror or exc})") from None
    if stat.S_ISDIR(mode):
        raise StoreError(f"{what} {p} is a folder; give a file name (e.g. {p / DEFAULT_STORE_NAME})")
    if not stat.S_ISREG(mode):
        kind = ("a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
                "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "special")
        raise StoreError(f"{what} {p} is {kind}, not a regular file; give a file name in a folder "
                         "you own (e.g. OUT/results.sqlite)")
    return p


def _lock_holders(path: Path) -> list[int]:
    """PIDs of other processes holding a write lock on the store (its file
    or its WAL index), from ``/proc/locks``; [] where that is not known."""
    inodes = set()
    for suffix in ("", "-shm"):
        try:
            st = os.stat(str(path) + suffix)
        except OSError:
            continue
        inodes.add((os.major(st.st_dev), os.minor(st.st_dev), st.st_ino))
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return []
    me, pids = os.getpid(), []
    for line in lines:
        parts = line.split()
        if "->" in parts:  # a waiter, not a holder
            continue
        try:
            kind, pid, where = parts[3], int(parts[4]), parts[5]
            major, minor, inode = where.split(":")
            key = (int(major, 16), int(minor, 16), int(inode))
        except (IndexError, ValueError):
            continue
        if kind == "WRITE" and key in inodes and pid != me and pid not in pids:
            pids.append(pid)
    return pids


def _unavailable(path: Path, exc: sqlite3.Error, doing: str, timeout: float) -> StoreUnavailable:
    """A :class:`StoreUnavailable` for a SQLite error ``exc`` met while
    ``doing`` (e.g. "writing 12 runs to"), with the cause in words."""
    name = getattr(exc, "sqlite_errorname", "") or ""
    text = str(exc).lower()
    if name.startswith("SQLITE_FULL") or "disk is full" in text:
        cause, retryable, advice = "disk full", True, "free some space, then resume"
    elif name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")) or "locked" in text or "busy" in text:
        pids = _lock_holders(path)
        who = f"PID {', '.join(map(str, pids))}" if pids else "another process (PID unknown)"
        cause, retryable = f"locked by {who}", True
        advice = (f"waited {timeout:g} s (--store-timeout); resume when that process is done, "
                  "or give a larger --store-timeout")
    elif name.startswith("SQLITE_READONLY") or "readonly" in text or "read-only" in text:
        cause, retryable = "read-only", False
        advice = "make the file and its folder writable, or give another --store; its rows are intact"
    elif name.startswith("SQLITE_IOERR") or "i/o error" in text:
        cause, retryable, advice = "I/O error", True, "check the disk (full? file-size limit?), then resume"
    elif name.startswith("SQLITE_CANTOPEN") or "unable to open" in text:
        cause, retryable = "cannot be opened", False
        advice = "check that its folder is writable, or give another --store"
    else:
        cause, retryable, advice = f"SQLite error ({exc})", True, "resume when the cause is fixed"
    detail = "" if cause.startswith("SQLite error") else f" (SQLite says: {exc})"
    return StoreUnavailable(f"results store {path}: {cause} while {doing} it{detail}; {advice}",
                            cause=cause, retryable=retryable)


def _rollback(db: sqlite3.Connection) -> None:
    """Roll back the open transaction, if SQLite has not already (it does
    after SQLITE_FULL and some I/O errors)."""
    if db.in_transaction:
        try:
            db.execute("ROLLBACK")
        except sqlite3.Error:
            pass


_LIST_KEYS = ("mzsm_per_step", "impact_energy_loss", "mse_per_joint")


def _tampered(path: Path, where: str, why: str) -> StoreError:
    return StoreError(f"results store {path}: {where} is damaged: {why}; run without --resume to "
                      "replace its row, or give another --store")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_row(path: Path, where: str, kind: str, summary: Any, timing: Any, error_type: Any,
               error: Any, saved: Any, save_error: Any) -> None:
    """Refuse a stored row that this code could not have written (a
    tampered file): the types every reader of a result relies on."""

    if not isinstance(timing, dict) or not all(_is_number(v) for v in timing.values()):
        raise _tampered(path, where, "its timing is not an object of numbers")
    for name, value in (("error_type", error_type), ("error", error), ("saved", saved),
                        ("save_error", save_error)):
        if value is not None and not isinstance(value, str):
            raise _tampered(path, where, f"its {name} is {type(value).__name__}, not text")
    if summary is None:
        if error_type is None:
            raise _tampered(path, where, "it has neither a summary nor an error")
        return
    if not isinstance(summary, dict):
        raise _tampered(path, where, f"its summary is a JSON {type(summary).__name__}, not an object")
    missing = [k for k in SUMMARY_KEYS if k not in summary]
    if missing:
        raise _tampered(path, where, f"its summary lacks {', '.join(missing)}")
    for key in SUMMARY_KEYS:
        value = summary[key]
        ok = (isinstance(value, list) and all(_is_number(v) for v in value) if key in _LIST_KEYS
              else _is_number(value) or isinstance(value, bool))
        if not ok:
            raise _tampered(path, where, f"its summary's {key} is {value!r}")
