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
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

from .. import __version__
from .store_faults import (  # noqa: F401
    BUSY_TIMEOUT_S,
    DEFAULT_STORE_NAME,
    EXIT_TEMPFAIL,
    EXIT_USAGE,
    StoreError,
    StoreTarget,
    StoreUnavailable,
    _check_row,
    _rollback,
    _tampered,
    _unavailable,
    check_store_path,
)

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

if TYPE_CHECKING:  # pragma: no cover
    from .runs import RunResult, RunSpec

__all__ = ["ResultStore", "StoreError", "StoreUnavailable", "StoreTarget", "DEFAULT_STORE_NAME",
           "RESULT_OPTIONS", "SCHEMA_VERSION", "BUSY_TIMEOUT_S", "EXIT_TEMPFAIL", "config_hash",
           "code_fingerprint", "remove_store", "check_store_path"]

#: Spec options that change a run's numbers (part of the key). ``save_dir``
#: only says where the record goes; options starting with ``test_`` are
#: fault-injection hooks of the test suite.
RESULT_OPTIONS = ("replay_estimator",)
#: ``PRAGMA user_version`` of the layout below.
SCHEMA_VERSION = 1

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
