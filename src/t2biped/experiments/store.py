"""The results store: every finished run of a grid, on disk, as soon as its chunk is done.

A grid of thousands of runs can take hours; a Ctrl-C, a SIGTERM from a
batch system, a worker killed by the OOM killer or a power cut must not
cost the runs already done. :func:`~t2biped.experiments.runner.run_grid`
writes each chunk's results to a :class:`ResultStore` (one SQLite
transaction per chunk, from the main process) the moment the chunk comes
back, and with ``resume=True`` takes the runs it finds there instead of
running them again.

A stored run is found by its **key**: the configuration hash (SHA-256 of
the spec's ``kind``, its ``config`` and the options that change its numbers,
:data:`RESULT_OPTIONS`), its seed, the project version
(``t2biped.__version__``) and a fingerprint of the installed package's
code and data (:func:`code_fingerprint`: its ``.py``, ``.toml`` and ``.urdf``
files, so that an edited source file or a recalibrated preset never serves
results of the old code). A run is a pure function of its key, so a stored
result is the result the run would give again: resumed tables are the
tables of an uninterrupted run (timings aside, which are stored too and
are those of the run that produced the numbers).

What is stored per run (table ``runs``, one row per key):

==================  =========================================================
``config_hash``     hex SHA-256 of ``{"kind", "config", "options"}`` (JSON, sorted keys)
``seed``            the run's seed
``version``         ``t2biped.__version__`` of the process that ran it
``code``            :func:`code_fingerprint` of that process
``kind``            ``simulate`` or ``replay``
``grp``             the spec's group label (for people reading the file)
``config``          the spec's configuration, JSON
``options``         the result-relevant options, JSON
``summary``         the run's summary, JSON (floats exact: ``repr``), NULL if it failed
``timing``          wall-clock timings (s), JSON
``error_type``      exception type of a failed run, else NULL
``error``           its message
``fell``            1 when that exception was a SimulationError
``saved``           path of the run record written by ``--save-runs``, or NULL
``save_error``      why that record could not be written, or NULL
``created``         Unix time the row was written
==================  =========================================================

Failed runs are stored too (a run that falls falls again with the same
seed); runs lost to the machinery (a worker that died, a Dask task that
failed) are not, and run again on ``resume``. Deterministic
configurations (``SimConfig.deterministic``) run for their first seed only;
the store holds that run, and the other seeds are copied from it again on
resume, exactly as in an uninterrupted grid.

Safety: the database is in WAL mode and each chunk is one transaction,
so a process killed at any point leaves every committed chunk and none of
a half-written one. Several processes may read the store while one writes
(the tests poll it); two grids writing the same store at once wait for each
other's transactions (busy timeout ``timeout``, default
:data:`BUSY_TIMEOUT_S`, the CLI's ``--store-timeout``). The file is
plain SQLite: ``sqlite3 out/results.sqlite 'select grp, seed, summary from
runs'`` reads it.

Faults (issue 23). Opening tells apart a file that is not ours
(:class:`StoreError`: not SQLite, tables of another program, a ``runs``
table of another layout, a newer layout, a device node such as
``/dev/null``) from a store that is ours but cannot be written now
(:class:`StoreUnavailable`: locked by another process beyond the timeout,
read-only, disk full, an I/O error); the latter's message gives no
destructive advice. A write that fails raises :class:`StoreUnavailable`
with the cause in words (``disk full``, ``locked by PID 123``,
``read-only``, ``I/O error``), whether it is worth retrying
(``retryable``) and the exit status the CLI gives (75, EX_TEMPFAIL, when
retryable; 2 otherwise); the transaction is rolled back, so the store
keeps every earlier chunk and none of this one. :func:`~.runner.run_grid`
retries the chunk once after a backoff, then stops the grid as an
interrupt does. A row that does not read back as ours (a summary that is
not an object, bad JSON: a tampered file) raises :class:`StoreError`
naming the store and the row.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import sqlite3
import stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

from ..errors import T2BipedError

if TYPE_CHECKING:  # pragma: no cover
    from .runs import RunResult, RunSpec

__all__ = ["ResultStore", "StoreError", "StoreUnavailable", "StoreTarget", "DEFAULT_STORE_NAME",
           "RESULT_OPTIONS", "SCHEMA_VERSION", "BUSY_TIMEOUT_S", "EXIT_TEMPFAIL", "config_hash",
           "code_fingerprint", "remove_store", "check_store_path"]

#: File name of the store in an experiment's ``--out`` folder.
DEFAULT_STORE_NAME = "results.sqlite"
#: Spec options that change a run's numbers (part of the key). ``save_dir``
#: only says where the record goes; options starting with ``test_`` are
#: fault-injection hooks of the test suite.
RESULT_OPTIONS = ("replay_estimator",)
#: ``PRAGMA user_version`` of the layout below.
SCHEMA_VERSION = 1
#: Seconds a write waits for another process's transaction on the same store
#: (default of ``--store-timeout``).
BUSY_TIMEOUT_S = 30.0
#: Exit status of a retryable store fault (``EX_TEMPFAIL`` of sysexits.h).
EXIT_TEMPFAIL = 75
#: Exit status of a store fault the user must fix (read-only, damaged).
EXIT_USAGE = 2

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    config_hash TEXT NOT NULL,
    seed        INTEGER NOT NULL,
    version     TEXT NOT NULL,
    code        TEXT NOT NULL,
    kind        TEXT NOT NULL,
    grp         TEXT NOT NULL,
    config      TEXT NOT NULL,
    options     TEXT NOT NULL,
    summary     TEXT,
    timing      TEXT NOT NULL,
    error_type  TEXT,
    error       TEXT,
    fell        INTEGER NOT NULL DEFAULT 0,
    saved       TEXT,
    save_error  TEXT,
    created     REAL NOT NULL,
    PRIMARY KEY (config_hash, seed, version, code)
);
"""
_COLUMNS = ("config_hash", "seed", "version", "code", "kind", "grp", "config", "options", "summary",
            "timing", "error_type", "error", "fell", "saved", "save_error", "created")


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


def _json(value: Any) -> str:
    # allow_nan: a NaN or inf summary value (no sample outside the sole...)
    # round-trips as NaN/Infinity; floats are written with repr (exact).
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def result_options(spec: "RunSpec") -> dict[str, Any]:
    """The options of ``spec`` that change its numbers (:data:`RESULT_OPTIONS`)."""
    return {k: spec.options[k] for k in RESULT_OPTIONS if k in spec.options}


def config_hash(spec: "RunSpec") -> str:
    """Hex SHA-256 identifying what a spec computes, its seed aside."""
    payload = {"kind": spec.kind, "config": dict(spec.config), "options": result_options(spec)}
    return hashlib.sha256(_json(payload).encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """First 16 hex digits of a SHA-256 over the installed t2biped package's
    ``.py``, ``.toml`` and ``.urdf`` files (relative path and bytes), so a
    changed source or preset file gives new keys."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    files = sorted(p for ext in ("*.py", "*.toml", "*.urdf") for p in root.rglob(ext)
                   if "__pycache__" not in p.parts)
    for p in files:
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _version() -> str:
    from .. import __version__

    return __version__


def remove_store(path: str | os.PathLike[str]) -> bool:
    """Delete a store file and its WAL/shared-memory companions (``--fresh``);
    True if there was one. Refuses a path that is a folder."""
    p = check_store_path(path)
    existed = p.exists()
    for suffix in ("", "-wal", "-shm", "-journal"):
        try:
            Path(str(p) + suffix).unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise StoreError(f"cannot remove the results store {p}{suffix}: {exc.strerror or exc}") from None
    return existed


class ResultStore:
    """An open results store (SQLite file at ``path``, created if absent).

    Use it as a context manager, or call :meth:`close`. Only the process
    that created the object uses its connection (workers never touch it).
    """

    def __init__(self, path: str | os.PathLike[str], *, timeout: float = BUSY_TIMEOUT_S) -> None:
        if isinstance(path, StoreTarget):
            path, timeout = path.path, path.timeout
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout >= 0):
            raise StoreError(f"the store timeout must be a time >= 0 s, got {timeout!r}")
        self.path = check_store_path(path)
        self.timeout = float(timeout)
        if not self.path.parent.is_dir():
            raise StoreError(f"results store {self.path}: its folder {self.path.parent} does not exist")
        self.version = _version()
        self.code = code_fingerprint()
        try:
            self._db = sqlite3.connect(str(self.path), timeout=self.timeout, isolation_level=None)
        except sqlite3.Error as exc:
            raise _unavailable(self.path, exc, "opening", self.timeout) from None
        try:
            self._setup()
        except StoreError:
            self._db.close()
            raise
        except sqlite3.DatabaseError as exc:
            self._db.close()
            name = getattr(exc, "sqlite_errorname", "") or ""
            if name.startswith(("SQLITE_NOTADB", "SQLITE_CORRUPT")) or "not a database" in str(exc):
                raise StoreError(f"{self.path} is not a t2biped results store (SQLite says: {exc}); "
                                 "give another --store or delete the file") from None
            raise _unavailable(self.path, exc, "opening", self.timeout) from None

    def _not_ours(self, why: str) -> StoreError:
        return StoreError(f"{self.path} is not a t2biped results store: {why}; give another --store "
                          "or delete the file")

    def _setup(self) -> None:
        db = self._db
        found = db.execute("PRAGMA user_version").fetchone()[0]
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if found > SCHEMA_VERSION:
            raise StoreError(f"results store {self.path} has layout {found}, newer than this "
                             f"t2biped's ({SCHEMA_VERSION}); use a newer t2biped or another --store")
        if tables and "runs" not in tables:
            raise self._not_ours(f"it has tables {sorted(tables)} but no 'runs'")
        if "runs" in tables:
            columns = tuple(r[1] for r in db.execute("PRAGMA table_info(runs)"))
            if sorted(columns) != sorted(_COLUMNS):
                missing = [c for c in _COLUMNS if c not in columns]
                extra = [c for c in columns if c not in _COLUMNS]
                raise self._not_ours(f"its 'runs' table has another layout (missing columns "
                                     f"{missing}, unknown {extra})")
        # WAL: readers do not block the writer; a killed writer loses only
        # its uncommitted transaction. Falls back silently where WAL is not
        # possible (some network file systems): still one transaction per chunk.
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        db.execute("BEGIN IMMEDIATE")
        try:
            for statement in _SCHEMA.strip().split(";"):
                if statement.strip():
                    db.execute(statement)
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            db.execute("COMMIT")
        except BaseException:
            _rollback(db)
            raise

    # -- context manager -------------------------------------------------
    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        if getattr(self, "_db", None) is not None:
            self._db.close()
            self._db = None  # type: ignore[assignment]

    # -- reading -----------------------------------------------------------
    def __len__(self) -> int:
        """Rows of this version and code (what a resume can use)."""
        return self._db.execute("SELECT count(*) FROM runs WHERE version=? AND code=?",
                                (self.version, self.code)).fetchone()[0]

    def get(self, specs: Mapping[int, "RunSpec"]) -> dict[int, "RunResult"]:
        """Stored results of the given specs (by index), for those found.

        A spec with ``options['save_dir']`` is found only if its stored
        record file is in that folder and still exists (else it runs again
        and writes it); without ``save_dir`` the stored record path is not
        reported (this invocation did not ask for records).
        """
        from .runs import RunResult

        out: dict[int, RunResult] = {}
        query = ("SELECT rowid, summary, timing, error_type, error, fell, saved, save_error FROM runs "
                 "WHERE config_hash=? AND seed=? AND version=? AND code=?")
        for index, spec in specs.items():
            h = config_hash(spec)
            try:
                row = self._db.execute(query, (h, spec.seed, self.version, self.code)).fetchone()
            except sqlite3.Error as exc:  # locked (no WAL), I/O error, damaged
                raise _unavailable(self.path, exc, "reading", self.timeout) from None
            if row is None:
                continue
            rowid, summary, timing, error_type, error, fell, saved, save_error = row
            where = f"row {rowid} ({spec.group}, seed {spec.seed})"
            summary = None if summary is None else self._read_json(summary, "summary", where)
            timing = self._read_json(timing, "timing", where)
            _check_row(self.path, where, spec.kind, summary, timing, error_type, error, saved, save_error)
            save_dir = spec.options.get("save_dir")
            if save_dir:
                if (summary is not None and (saved is None or Path(saved).parent != Path(save_dir)
                                             or not Path(saved).is_file())):
                    continue
            else:
                saved, save_error = None, None
            out[index] = RunResult(index=index, spec=spec, summary=summary,
                                   timing=timing, error_type=error_type, error=error,
                                   fell=bool(fell), saved=saved, save_error=save_error, from_store=True)
        return out

    def _read_json(self, text: Any, column: str, where: str) -> Any:
        if not isinstance(text, str):
            raise _tampered(self.path, where, f"its {column} is {type(text).__name__}, not JSON text")
        try:
            return json.loads(text)
        except (ValueError, RecursionError) as exc:
            raise _tampered(self.path, where, f"its {column} is not valid JSON ({exc})") from None

    # -- writing -----------------------------------------------------------
    def put(self, results: Iterable["RunResult"]) -> int:
        """Write ``results`` in one transaction (a row per key, replacing an
        older row of the same key); return how many were written. Results
        marked ``transient`` (lost to the machinery) and deduplicated copies
        are skipped."""
        now = time.time()
        rows = []
        for r in results:
            if r.transient or r.deduplicated or r.from_store:
                continue
            spec = r.spec
            rows.append((config_hash(spec), spec.seed, self.version, self.code, spec.kind, spec.group,
                         _json(dict(spec.config)), _json(result_options(spec)),
                         None if r.summary is None else _json(r.summary), _json(r.timing),
                         r.error_type, r.error, int(bool(r.fell)), r.saved, r.save_error, now))
        if not rows:
            return 0
        try:
            self._write(rows)
        except sqlite3.Error as exc:
            _rollback(self._db)
            raise _unavailable(self.path, exc, f"writing {len(rows)} runs to", self.timeout) from None
        except BaseException:
            _rollback(self._db)
            raise
        return len(rows)

    def _write(self, rows: Sequence[tuple[Any, ...]]) -> None:
        """One transaction inserting ``rows`` (raises sqlite3.Error as is)."""
        marks = ",".join("?" * len(_COLUMNS))
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        db.executemany(f"INSERT OR REPLACE INTO runs ({','.join(_COLUMNS)}) VALUES ({marks})", rows)
        db.execute("COMMIT")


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
    from .summary import SUMMARY_KEYS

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


def open_store(store: "ResultStore | StoreTarget | str | os.PathLike[str] | None"
               ) -> tuple["ResultStore | None", bool]:
    """``(store, owned)``: an open store for a path or a :class:`StoreTarget`
    (owned: close it after), or the given one."""
    if store is None or isinstance(store, ResultStore):
        return store, False
    return ResultStore(store), True


def prepare_store(store: "ResultStore | StoreTarget | str | os.PathLike[str] | bool | None",
                  out_dir: "str | os.PathLike[str] | None", *, resume: bool = False,
                  fresh: bool = False) -> "ResultStore | StoreTarget | Path | None":
    """The store an experiment uses, from its ``store`` argument.

    ``True`` (the experiments' default): ``out_dir/results.sqlite``, or no
    store without ``out_dir``; ``None``/``False``: no store; a path or an
    open :class:`ResultStore`: that one. ``fresh`` deletes the file first
    (a new, empty store); ``resume`` needs a store, and excludes ``fresh``.
    A :class:`StoreTarget` (path and lock timeout) is passed on as it is.
    """
    if resume and fresh:
        raise ValueError("--resume and --fresh exclude each other (resume keeps the stored runs, "
                         "fresh deletes them)")
    if store is True:
        store = None if out_dir is None else Path(os.fspath(out_dir)) / DEFAULT_STORE_NAME
    elif store is False:
        store = None
    if store is None:
        if resume:
            raise ValueError("--resume needs a results store (it is kept in the --out folder "
                             "unless --no-store is given)")
        return None
    if isinstance(store, ResultStore):
        if fresh:
            raise ValueError("fresh=True needs a store path, not an open store")
        return store
    if isinstance(store, StoreTarget):
        check_store_path(store.path)
        if fresh:
            remove_store(store.path)
        return store
    path = check_store_path(store)
    if fresh:
        remove_store(path)
    return path
