"""Where the runs of a grid execute: :class:`Backend` (serial, joblib/loky,
Dask), the chunk iterators of each, worker-death resubmission, and the
signal guard of an interruptible grid. See :mod:`.runner`.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Sequence

from .runs import DEFAULT_RETRIES, MAX_CHUNK, RunResult, RunSpec, _lockstep_key, _worker_chunk, run_chunk
from .watchdog import Watched, watch_parent

# Imports inside functions are lazy on purpose: joblib, tqdm and Dask load only with the backend that uses them.

__all__ = ["Backend"]

@dataclass(frozen=True)
class Backend:
    """Where a grid runs.

    ``jobs``: local worker processes (joblib, loky backend); ``1`` runs
    serially in this process, ``None`` uses every core (``os.cpu_count()``).
    ``scheduler``: address of a running Dask scheduler (``tcp://HOST:PORT``);
    its workers must have t2biped installed. ``dask_local``: start a
    ``distributed.LocalCluster`` with that many single-threaded worker
    processes on 127.0.0.1, and close it afterwards. ``chunk_size``: runs
    per task (None: automatic). At most one of ``scheduler`` and
    ``dask_local``; with either, ``jobs`` must be left None. ``retries``:
    how many times per grid the chunks that had not finished are resubmitted
    after joblib/loky worker processes died (0: never).
    """

    jobs: int | None = None
    scheduler: str | None = None
    dask_local: int | None = None
    chunk_size: int | None = None
    retries: int = DEFAULT_RETRIES

    def __post_init__(self) -> None:
        for name in ("jobs", "dask_local", "chunk_size"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"{_option(name)} must be an integer >= 1, got {value!r}")
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or self.retries < 0:
            raise ValueError(f"--retries must be an integer >= 0, got {self.retries!r}")
        if self.scheduler is not None and self.dask_local is not None:
            raise ValueError("give either --scheduler ADDR or --dask-local N, not both")
        if self.jobs is not None and (self.scheduler is not None or self.dask_local is not None):
            raise ValueError("--jobs sets local processes; it cannot be combined with "
                             "--scheduler or --dask-local (the Dask cluster's workers do the work)")
        if self.scheduler is not None:
            if not isinstance(self.scheduler, str) or not self.scheduler.strip():
                raise ValueError(f"--scheduler must be an address such as tcp://HOST:PORT, "
                                 f"got {self.scheduler!r}")

    @property
    def kind(self) -> str:
        if self.scheduler is not None or self.dask_local is not None:
            return "dask"
        return "serial" if self.n_jobs == 1 else "joblib"

    @property
    def n_jobs(self) -> int:
        return self.jobs if self.jobs is not None else (os.cpu_count() or 1)

    def describe(self) -> str:
        if self.scheduler is not None:
            return f"dask scheduler {self.scheduler}"
        if self.dask_local is not None:
            return f"dask LocalCluster, {self.dask_local} worker processes"
        if self.n_jobs == 1:
            return "serial (1 process)"
        return f"joblib/loky, {self.n_jobs} processes"


def _option(name: str) -> str:
    return {"jobs": "--jobs", "dask_local": "--dask-local", "chunk_size": "chunk_size"}[name]


def _chunks(indexed: Sequence[tuple[int, RunSpec]], n_workers: int,
            chunk_size: int | None) -> list[list[tuple[int, RunSpec]]]:
    """``(index, spec)`` pairs cut into the tasks sent to workers, at most ``size`` runs each
    (``chunk_size``, else about four chunks per worker and at most :data:`MAX_CHUNK`).

    Cut where the lockstep batches of :func:`~.runs.run_chunk` end: the runs of one
    configuration (its seeds, noise levels and readings: :func:`~.runs._lockstep_key`),
    gathered in the order the configurations first appear, are split only when there are
    more of them than ``size``, then into nearly equal pieces (20 at size 16: 10 + 10, not
    16 + 4), and pieces are packed in order into chunks of at most ``size``. A cut through a
    configuration would step its runs in two smaller batches, each paying the per-sample
    overhead of a whole batch (measured: table3's 10-seed grid in 77 lockstep batches
    instead of 30; gathering its readings and noise levels makes that 10). Results are the
    same either way (a run is the same in any batch).
    """
    if chunk_size is None:
        chunk_size = max(1, min(MAX_CHUNK, math.ceil(len(indexed) / (4 * max(1, n_workers)))))
    pieces: list[list[tuple[int, RunSpec]]] = []
    for group in _key_groups(list(indexed), _lockstep_key):
        n = math.ceil(len(group) / chunk_size)
        bounds = [round(i * len(group) / n) for i in range(n + 1)]
        pieces += [group[a:b] for a, b in zip(bounds, bounds[1:])]
    chunks: list[list[tuple[int, RunSpec]]] = []
    for piece in pieces:
        if chunks and len(chunks[-1]) + len(piece) <= chunk_size:
            chunks[-1] += piece
        else:
            chunks.append(list(piece))
    return chunks


def _key_groups(indexed: list, key) -> list[list]:
    """Items with the same ``key(spec)`` gathered, in the order their key first appears (None: each
    item alone, in its place): a grid lists its readings outermost, and one configuration's
    readings, noise levels and seeds step in one lockstep batch."""
    groups: list[list] = []
    where: dict[Any, list] = {}
    for item in indexed:
        k = key(item[1])
        if k is None:
            groups.append([item])
        elif k in where:
            where[k].append(item)
        else:
            where[k] = [item]
            groups.append(where[k])
    return groups


def _progress(total: int, desc: str, enabled: bool | None):
    from tqdm.auto import tqdm

    # enabled=None: show the bar only on a terminal (tqdm's disable=None).
    disable = None if enabled is None else not enabled
    return tqdm(total=total, desc=desc, unit="run", disable=disable, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)


def _lost(chunk: Sequence[tuple[int, RunSpec]], error_type: str, message: str) -> list[RunResult]:
    """Failed, transient results for the runs of a chunk the machinery lost."""
    return [RunResult(index=i, spec=s, error_type=error_type, error=message, transient=True)
            for i, s in chunk]


def _note(text: str) -> None:
    """A line on stderr that does not break a tqdm bar."""
    try:
        from tqdm.auto import tqdm

        tqdm.write(text, file=sys.stderr)
    except ImportError:  # pragma: no cover - dependency declared
        print(text, file=sys.stderr)


def _iter_joblib(chunks, n_jobs: int, retries: int, notes: list[str]):
    """Chunks on a loky pool; after a worker died, the chunks that had not
    come back go to a fresh pool, at most ``retries`` times (``notes``
    receives a line per retry); then they come back as transient failures."""
    from joblib import Parallel, delayed
    from joblib.externals.loky.process_executor import BrokenProcessPool

    remaining = {chunk[0][0]: chunk for chunk in chunks}
    while remaining:
        parallel = Parallel(n_jobs=n_jobs, backend="loky", batch_size=1, pre_dispatch="2*n_jobs",
                            return_as="generator_unordered")
        # Watched: each worker ends itself within seconds if this process dies
        # (kill -9), instead of idling for loky's 300 s timeout.
        task = Watched(_worker_chunk, os.getpid())
        stream = parallel(delayed(task)(chunk) for chunk in list(remaining.values()))
        try:
            for chunk_results in stream:
                remaining.pop(chunk_results[0].index, None)
                yield chunk_results
        except BrokenProcessPool as exc:  # TerminatedWorkerError: a worker was killed
            n_runs = sum(len(c) for c in remaining.values())
            what = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")
            if len(notes) >= retries:
                message = (f"a worker process died {len(notes) + 1} times ({what}); retries exhausted "
                           f"(--retries {retries}); run again with --resume")
                _note(f"t2biped: {message}: {n_runs} runs in {len(remaining)} chunks not done")
                for chunk in list(remaining.values()):
                    yield _lost(chunk, type(exc).__name__, message)
                return
            note = (f"a worker process died ({what}); resubmitting {len(remaining)} unfinished chunks "
                    f"({n_runs} runs), retry {len(notes) + 1} of {retries}")
            notes.append(note)
            _note(f"t2biped: {note}")
        finally:
            # On an interrupt or a store fault: joblib aborts and stops its
            # workers; its warning about finished tasks left unused is noise
            # there (the caller reports the stop in one line).
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=r".*tasks have been successfully executed",
                                        category=UserWarning)
                stream.close()


def _ignore_sigint() -> None:
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # pragma: no cover - not the worker's main thread
        pass


def _make_ignore_sigint_plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        """Worker plugin: the worker process ignores SIGINT (setup runs in
        the worker's event loop, its main thread)."""

        def setup(self, worker: Any) -> None:
            _ignore_sigint()

    return IgnoreSigint()


def _make_watch_plugin(pid: int):
    """A worker plugin that starts :func:`~.watchdog.watch_parent` of
    process ``pid`` (this one) in every worker of our LocalCluster: they
    end themselves when this process dies."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class WatchParent(WorkerPlugin):
        def setup(self, worker: Any) -> None:
            watch_parent(pid)

    return WatchParent()


class _DaskSession:
    """A Dask client (and the LocalCluster it owns, if any), closed on exit."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.cluster = None
        self.client = None

    def __enter__(self) -> "_DaskSession":
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - dependency declared
            raise ImportError("the Dask backend needs the 'distributed' package "
                              f"(pip install 'dask[distributed]'): {exc}") from exc
        try:
            if self.backend.dask_local is not None:
                # Loopback only. The scheduler always runs an HTTP server
                # (health, metrics): a free port on 127.0.0.1, no dashboard,
                # rather than the default :8787 that another cluster may hold.
                self.cluster = LocalCluster(n_workers=self.backend.dask_local, threads_per_worker=1,
                                            processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0",
                                            scheduler_kwargs={"dashboard": False})
                self.client = Client(self.cluster)
                # Our workers leave SIGINT to this process (a terminal's
                # Ctrl-C reaches them too); workers restarted later as well.
                self.client.register_plugin(_make_ignore_sigint_plugin(), name="t2biped-ignore-sigint")
                # ... and do not outlive it (kill -9 of this process).
                self.client.register_plugin(_make_watch_plugin(os.getpid()), name="t2biped-watch-parent")
            else:
                self.client = Client(self.backend.scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            self.__exit__(None, None, None)
            where = self.backend.scheduler or "a local cluster"
            raise ValueError(f"cannot connect to the Dask scheduler at {where}: {exc}") from None
        except ValueError as exc:
            self.__exit__(None, None, None)
            raise ValueError(f"bad Dask scheduler address {self.backend.scheduler!r}: {exc}") from None
        return self

    def n_workers(self) -> int:
        workers = self.client.scheduler_info().get("workers", {})
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None


def _iter_dask(session: _DaskSession, chunks):
    from distributed import as_completed

    futures = session.client.map(run_chunk, chunks, pure=False)
    owner = {f.key: chunk for f, chunk in zip(futures, chunks)}
    try:
        for future in as_completed(futures):
            try:
                yield future.result()
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as exc:  # noqa: BLE001 - a lost worker fails its chunk only
                yield _lost(owner[future.key], type(exc).__name__, f"the Dask task failed: {exc}")
    finally:
        session.client.cancel([f for f in futures if not f.done()])


class _SignalGuard:
    """While a grid runs: SIGINT and SIGTERM raise KeyboardInterrupt in the
    main thread, except inside :meth:`critical` (a store transaction), where
    the signal is held until the block ends. Installed only in the main
    thread, and not over a signal the process ignores (``nohup``)."""

    def __init__(self) -> None:
        self.signame: str | None = None
        self._depth = 0
        self._pending = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "_SignalGuard":
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(signum) is not signal.SIG_IGN:
                    self._old[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        for signum, handler in self._old.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
        self._old.clear()

    def _handle(self, signum: int, frame: Any) -> None:
        self.signame = signal.Signals(signum).name
        if self._depth:
            self._pending = True
            return
        raise KeyboardInterrupt(self.signame)

    @contextmanager
    def critical(self):
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if self._pending and not self._depth:
                self._pending = False
                raise KeyboardInterrupt(self.signame)


def _silence_distributed_logs() -> None:
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _quiet_dask_shutdown(session: "_DaskSession") -> None:
    """After an interrupt, closing a cluster with tasks in flight makes
    distributed log warnings and errors (some with tracebacks) about
    cancelled tasks and closed streams: silence them here and, for our own
    LocalCluster, in its workers; the interrupt is reported once by the caller."""
    _silence_distributed_logs()
    if session.cluster is not None and session.client is not None:
        try:
            session.client.run(_silence_distributed_logs)
        except Exception:  # noqa: BLE001 - best effort, the cluster is closed next
            pass
