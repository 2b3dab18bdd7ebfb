"""Monte Carlo runner: a grid of (configuration, noise level, seed) runs.

A grid is a list of :class:`RunSpec` -- a configuration (the keyword
arguments of :class:`~t2biped.sim.SimConfig`, plain JSON-able values), a
seed and a group label. :func:`run_grid` executes it

* serially in this process (``Backend(jobs=1)``),
* on a joblib/loky process pool (``Backend(jobs=N)``; ``jobs=None`` = every
  core, ``os.cpu_count()``),
* on a Dask cluster (``Backend(scheduler="tcp://HOST:PORT")``), or on a
  ``distributed.LocalCluster`` it starts and stops itself
  (``Backend(dask_local=N)``, loopback only, one thread per worker),

and returns one :class:`RunResult` per spec, in the order of the specs.

Why the numbers cannot depend on the backend or the worker count: a task is
a pure function of its spec. Every random number of a run comes from its
own seed (``simulate`` spawns the noise and the filter streams from it), no
state survives from one task to the next in a worker, and results are put
back in spec order whatever order they finish in.

Failures are per run: an exception inside a run (a robot that falls raises
:class:`~t2biped.errors.SimulationError`; anything else is caught too) is
kept in that run's result with its type and message, and the rest of the
grid carries on. A failure of the machinery is not a result: a joblib/loky
worker that dies (``kill -9``, the OOM killer; ``TerminatedWorkerError``)
makes the grid resubmit the chunks that had not come back, at most
``Backend.retries`` times per grid (a line on stderr each time, counted in
:attr:`GridResult.retries`); Dask reschedules the tasks of a lost worker
itself. Runs still lost after that are failed results marked
``transient``, never stored, and run again on ``resume``.

Results store and resume (:mod:`.store`): with ``store=``, every chunk's
results are written to the SQLite store (one transaction) as soon as the
chunk comes back; with ``resume=True`` the specs already stored under the
same key are taken from it instead of run. Numbers do not depend on it.

Interrupts: while :func:`run_grid` runs in the main thread, SIGINT (Ctrl-C)
and SIGTERM stop the grid: the workers are stopped, every finished chunk is
in the store (a signal that arrives during a store transaction waits for
its commit), and :class:`GridInterrupted` (a ``KeyboardInterrupt``) is
raised carrying the partial :class:`GridResult` -- or, with
``partial=True``, that partial result is returned (``GridResult.interrupted``
names the signal). Worker processes of the joblib backend ignore SIGINT
(a Ctrl-C at a terminal reaches the whole process group): the main process
stops them.

Store faults: when a chunk cannot be committed (disk full, the store
locked by another process beyond its timeout, read-only, an I/O error;
:class:`~.store.StoreUnavailable`), the commit is tried once more after
:func:`retry_backoff_s`; if it fails again the grid stops as on an
interrupt. The workers are stopped, the result holds the runs committed
so far (not the chunk in hand: the tables are those a ``resume`` starts
from), ``GridResult.store_fault`` names the cause, and with
``partial=True`` that result is returned; otherwise the
:class:`~.store.StoreUnavailable` is raised with the result in its
``grid``.

Tasks are sent in chunks of several runs (``Backend.chunk_size``; by default
about four chunks per worker, at most :data:`MAX_CHUNK` runs each, cut where a
configuration's lockstep batch ends) so that
the ~0.05 s runs are not dominated by dispatch overhead, while the progress
bar (tqdm, on stderr) still moves every second or so.

This module imports only the standard library at import time; workers
import the simulator on their first task.
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Iterable

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

if TYPE_CHECKING:  # pragma: no cover
    from .store import ResultStore

__all__ = [
    "RunSpec", "RunResult", "GridResult", "Backend", "run_grid", "run_spec", "run_chunk",
    "summary_from_record", "run_file_name", "MAX_CHUNK", "SUMMARY_KEYS", "GridInterrupted",
    "DEFAULT_RETRIES", "STORE_RETRY_BACKOFF_S", "retry_backoff_s",
]

#: Longest wait (s) before the one retry of a chunk whose commit failed.
STORE_RETRY_BACKOFF_S = 2.0


def retry_backoff_s(timeout: float) -> float:
    """Seconds to wait before retrying a failed commit: the store's lock
    timeout ``timeout`` (s), at most :data:`STORE_RETRY_BACKOFF_S`, at least 0.05 s."""
    return max(0.05, min(STORE_RETRY_BACKOFF_S, float(timeout)))

from .backends import (Backend, _chunks, _DaskSession, _iter_dask, _iter_joblib,  # noqa: F401
                       _progress, _quiet_dask_shutdown, _SignalGuard)
from .runs import (_KINDS, DEFAULT_RETRIES, MAX_CHUNK, SUMMARY_KEYS, GridInterrupted,  # noqa: F401
                   GridResult, RunResult, RunSpec, _deduplicate, run_chunk, run_file_name, run_spec,
                   summary_from_record)


def _iter_serial(chunks):
    """The serial backend: every chunk in this process, in order."""
    for chunk in chunks:
        yield run_chunk(chunk)


def run_grid(specs: Iterable[RunSpec], backend: Backend | None = None, *,
             progress: bool | None = None, desc: str = "runs", deduplicate: bool = True,
             store: "ResultStore | str | os.PathLike[str] | None" = None, resume: bool = False,
             partial: bool = False) -> GridResult:
    """Run every spec on ``backend``; results in spec order.

    ``progress``: True shows a tqdm bar on stderr, False hides it, None
    (default) shows it only when stderr is a terminal. ``deduplicate``: a
    deterministic configuration (no noise reaches it; ``SimConfig.deterministic``)
    runs for its first seed only; the other seeds get a copy of that result
    marked ``deduplicated`` (not with ``save_dir``, where every record is
    written).

    ``store``: a :class:`~t2biped.experiments.store.ResultStore` or the
    path of one (created if absent, closed at the end): each chunk's
    results are written to it as soon as the chunk is back. ``resume``:
    specs whose key is in the store are not run; their stored results are
    used (``from_store``). ``partial``: on SIGINT/SIGTERM return the
    finished runs (``GridResult.interrupted`` set) instead of raising
    :class:`GridInterrupted`.
    """
    from .store import StoreUnavailable, open_store

    all_specs = _check_specs(specs, resume, store)
    to_run, copies = _deduplicate(all_specs) if deduplicate else (list(range(len(all_specs))), {})
    backend = Backend() if backend is None else backend
    t0 = time.perf_counter()
    db, owned = open_store(store)
    results: dict[int, RunResult] = {}
    notes: list[str] = []
    workers = [backend.n_jobs if backend.kind != "dask" else 1]  # Dask: the cluster's, once it is up
    guard = _SignalGuard()
    fault: StoreUnavailable | None = None
    try:
        if resume:
            results.update(db.get({i: all_specs[i] for i in to_run}))
        n_from_store = len(results)
        pending = [(i, all_specs[i]) for i in to_run if i not in results]
        with guard:
            try:
                if pending:  # else everything came from the store: no workers to start
                    _run_pending(pending, backend, workers, desc, progress, notes,
                                 lambda stream, bar: _collect(stream, bar, db, guard, results))
            except KeyboardInterrupt:
                guard.signame = guard.signame or "SIGINT"
            except StoreUnavailable as exc:  # the workers are stopped (stream.close)
                fault = exc
    finally:
        if owned:
            db.close()
    _copy_deduplicated(results, copies, all_specs)
    interrupted = guard.signame
    if interrupted is None and fault is None and len(results) != len(all_specs):  # pragma: no cover
        missing = next(i for i in range(len(all_specs)) if i not in results)
        raise RuntimeError(f"{len(all_specs) - len(results)} runs returned no result "
                           f"(first: {all_specs[missing].describe()})")
    grid = GridResult(results=[results[i] for i in sorted(results)], wall_s=time.perf_counter() - t0,
                      backend=backend.describe(), n_workers=workers[0], n_specs=len(all_specs),
                      interrupted=interrupted, n_from_store=n_from_store, retries=len(notes),
                      retry_notes=notes, store=None if db is None else str(db.path),
                      store_fault=None if fault is None else fault.cause,
                      store_fault_message=None if fault is None else str(fault),
                      store_fault_status=None if fault is None else fault.exit_status)
    if interrupted is not None and not partial:
        raise GridInterrupted(grid)
    if fault is not None and not partial:
        fault.grid = grid
        raise fault
    return grid


def _check_specs(specs: Iterable[RunSpec], resume: bool, store) -> list[RunSpec]:
    """``specs`` as a list, every item a RunSpec; ``resume`` only with a store."""
    all_specs = list(specs)
    for s in all_specs:
        if not isinstance(s, RunSpec):
            raise TypeError(f"run_grid expects RunSpec items, got {type(s).__name__}")
    if resume and store is None:
        raise ValueError("resume needs a results store (store=PATH)")
    return all_specs


def _run_pending(pending: list, backend: Backend, workers: list[int], desc: str, progress: bool | None,
                 notes: list[str], collect) -> None:
    """Run the ``pending`` ``(index, spec)`` pairs on ``backend`` in chunks, handing the stream of chunk
    results and the progress bar to ``collect``. ``workers``: one item, the number of workers; with
    Dask set to the cluster's as soon as it is up, so that an interrupted grid reports it too. The
    stream is closed on the way out (the workers stop; Dask cancels the futures not done)."""
    from .store import StoreUnavailable

    if backend.kind == "dask":
        with _DaskSession(backend) as session:
            workers[0] = session.n_workers()
            stream = _iter_dask(session, _chunks(pending, workers[0], backend.chunk_size))
            try:
                with _progress(len(pending), desc, progress) as bar:
                    collect(stream, bar)
            except (KeyboardInterrupt, StoreUnavailable):
                _quiet_dask_shutdown(session)
                raise
            finally:
                stream.close()  # cancels the futures not done
        return
    chunks = _chunks(pending, workers[0], backend.chunk_size)
    stream = (_iter_serial(chunks) if workers[0] == 1
              else _iter_joblib(chunks, workers[0], backend.retries, notes))
    try:
        with _progress(len(pending), desc, progress) as bar:
            collect(stream, bar)
    finally:
        stream.close()


def _collect(stream, bar, db: "ResultStore | None", guard: _SignalGuard, results: dict[int, RunResult]) -> None:
    """Commit each chunk of ``stream`` to ``db`` and into ``results`` (a signal waits for both), counting
    the failed and fallen runs on ``bar``."""
    n_failed = n_fell = 0
    bar.set_postfix(failed=0, fell=0, refresh=False)  # visible from the start
    for chunk_results in stream:
        with guard.critical():  # a signal waits for this commit
            if db is not None:
                _commit(db, chunk_results)
            for r in chunk_results:
                results[r.index] = r
                n_failed += 0 if r.ok else 1
                n_fell += 1 if (r.ok and r.summary and r.summary.get("fell")) else 0
        bar.set_postfix(failed=n_failed, fell=n_fell, refresh=False)
        bar.update(len(chunk_results))


def _copy_deduplicated(results: dict[int, RunResult], copies: dict[int, int], all_specs: list[RunSpec]) -> None:
    """Give each deduplicated spec (``copies``: index -> the index that ran) a copy of its source's result."""
    for i, source in copies.items():
        r = results.get(source)
        if r is not None:
            results[i] = RunResult(index=i, spec=all_specs[i],
                                   summary=None if r.summary is None else dict(r.summary), timing={},
                                   error_type=r.error_type, error=r.error, fell=r.fell,
                                   deduplicated=True, transient=r.transient)


def _commit(db: "ResultStore", chunk_results) -> None:
    """Write one chunk's results; on a store fault wait
    :func:`retry_backoff_s` and try once more (raises the second fault)."""
    from .store import StoreUnavailable

    try:
        db.put(chunk_results)
    except StoreUnavailable:
        time.sleep(retry_backoff_s(db.timeout))
        db.put(chunk_results)
