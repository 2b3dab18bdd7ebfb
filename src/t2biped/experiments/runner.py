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

Tasks are sent in chunks of several runs (``Backend.chunk_size``; by default
about four chunks per worker, at most :data:`MAX_CHUNK` runs each) so that
the ~0.05 s runs are not dominated by dispatch overhead, while the progress
bar (tqdm, on stderr) still moves every second or so.

This module imports only the standard library at import time; workers
import the simulator on their first task.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import signal
import sys
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from .store import ResultStore

__all__ = [
    "RunSpec", "RunResult", "GridResult", "Backend", "run_grid", "run_spec", "run_chunk",
    "summary_from_record", "run_file_name", "MAX_CHUNK", "SUMMARY_KEYS", "GridInterrupted",
    "DEFAULT_RETRIES",
]

#: Largest number of runs sent to a worker in one task (about 1 s of work).
MAX_CHUNK = 16
#: Resubmissions of unfinished chunks after joblib/loky workers died, per grid.
DEFAULT_RETRIES = 2
#: Environment variable (testing aid): seconds every chunk sleeps before it
#: returns, in whichever process runs it, so that a test can interrupt a grid
#: midway. Never changes a number.
DELAY_ENV = "T2BIPED_TEST_CHUNK_DELAY_S"
#: Keys of a successful simulate-run's summary (all deterministic in the seed).
SUMMARY_KEYS = ("mzsm", "min_margin", "samples_outside", "n_samples", "frac_outside",
                "tipped", "first_tip_sample", "min_swing_clearance", "fell", "fall_time",
                "physical_fall", "max_foot_pitch", "completed", "steps_walked", "mzsm_per_step",
                "impact_energy_loss",
                "mse", "mse_per_joint", "estimator_recoveries")


@dataclass(frozen=True)
class RunSpec:
    """One run of a grid.

    ``config``: keyword arguments of :class:`~t2biped.sim.SimConfig`.
    ``seed``: the run's seed (non-negative int). ``group``: label of the
    configuration the run belongs to, used to aggregate and to report.
    ``kind``: ``"simulate"`` (one closed-loop run) or ``"replay"`` (a
    closed-loop run driven by ``config['estimator']``, with the estimator
    ``options['replay_estimator']`` replayed on its measurements and torques,
    see :mod:`.replay`). ``options``: ``save_dir`` (write the run record
    there, file name :func:`run_file_name`), ``replay_estimator``;
    ``test_kill_once`` (testing aid, for process pools only: a file path;
    the process running the spec kills itself with SIGKILL if that file
    does not exist yet, after creating it). Only ``replay_estimator``
    enters the results store's key (:data:`.store.RESULT_OPTIONS`).
    """

    config: Mapping[str, Any]
    seed: int
    group: str = ""
    kind: str = "simulate"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"RunSpec seed must be a non-negative int, got {self.seed!r}")
        if self.kind not in _KINDS:
            raise ValueError(f"RunSpec kind must be one of {sorted(_KINDS)}, got {self.kind!r}")

    def describe(self) -> str:
        """'t2flc+srukf@paper, noise w=0.001 v=0.001, seed 7' for messages."""
        c = self.config
        noise = f"w={c.get('process_noise', 'default')} v={c.get('measurement_noise', 'default')}"
        if "process_noise_on" in c:
            noise += f" on {c['process_noise_on']}"
        if c.get("plant", "rigid") != "rigid":
            noise += f", {c['plant']} plant"
        extra = f", replaying {self.options['replay_estimator']}" if self.kind == "replay" else ""
        return f"{self.group or 'run'} ({noise}{extra}), seed {self.seed}"


@dataclass
class RunResult:
    """What a run left: its summary (deterministic) or its failure, and timings.

    ``summary`` depends only on the spec (same seed, same numbers, on any
    backend); ``timing`` holds wall-clock measurements (seconds), which do
    not. ``error_type``/``error`` are set when the run raised; ``fell`` is
    True when that exception was a :class:`~t2biped.errors.SimulationError`
    (the simulated robot fell or diverged), False for any other exception.
    """

    index: int
    spec: RunSpec
    summary: dict[str, Any] | None = None
    timing: dict[str, float] = field(default_factory=dict)
    error_type: str | None = None
    error: str | None = None
    fell: bool = False
    saved: str | None = None
    save_error: str | None = None
    """Why ``--save-runs`` could not write this run's record (the summary is kept)."""
    deduplicated: bool = False
    """The run's configuration is deterministic (no noise reaches it): it was
    not simulated again, its summary is that of the first seed's run."""
    from_store: bool = False
    """Taken from the results store (``resume``), not run by this grid."""
    transient: bool = False
    """Lost to the machinery (a worker that died, a failed Dask task), not a
    result of the run: never stored, run again on ``resume``."""

    @property
    def ok(self) -> bool:
        return self.error_type is None

    @property
    def group(self) -> str:
        return self.spec.group

    @property
    def seed(self) -> int:
        return self.spec.seed

    def describe_failure(self) -> str:
        return f"{self.spec.describe()}: {self.error_type}: {self.error}"


class GridInterrupted(KeyboardInterrupt):
    """A grid stopped by SIGINT or SIGTERM; ``grid`` holds the runs that
    finished (all of them in the store, if there was one)."""

    def __init__(self, grid: "GridResult") -> None:
        super().__init__(f"grid interrupted by {grid.interrupted}: "
                         f"{len(grid.results)} of {grid.n_specs} runs finished")
        self.grid = grid


@dataclass
class GridResult:
    """The results of a grid, in spec order, and how the grid was run.

    ``results`` holds every spec's result -- or, when the grid was
    interrupted (``interrupted`` is then ``"SIGINT"`` or ``"SIGTERM"``),
    only those of the runs that finished, still in spec order (``n_specs``
    is the grid's size). ``n_from_store``: results taken from the store
    (resume); ``retries``: resubmissions after workers died, with a line
    each in ``retry_notes``; ``store``: path of the results store, if any.
    """

    results: list[RunResult]
    wall_s: float
    backend: str
    n_workers: int
    n_specs: int = -1
    interrupted: str | None = None
    n_from_store: int = 0
    retries: int = 0
    retry_notes: list[str] = field(default_factory=list)
    store: str | None = None

    def __post_init__(self) -> None:
        if self.n_specs < 0:
            self.n_specs = len(self.results)

    @property
    def partial(self) -> bool:
        """Some specs have no result (the grid was interrupted)."""
        return len(self.results) < self.n_specs

    def partial_line(self) -> str:
        """'PARTIAL: k of n runs ...' for the top of a table, '' when complete."""
        if not self.partial:
            return ""
        why = f" (interrupted by {self.interrupted})" if self.interrupted else ""
        return (f"PARTIAL: {len(self.results)} of {self.n_specs} runs{why}; the cells count only the "
                "finished runs. Run the same command with --resume to complete it.")

    @property
    def failures(self) -> list[RunResult]:
        return [r for r in self.results if not r.ok]

    @property
    def n_ok(self) -> int:
        return sum(r.ok for r in self.results)

    def summaries(self) -> list[dict[str, Any] | None]:
        return [r.summary for r in self.results]

    def failure_report(self, limit: int = 10) -> str:
        """Failures counted per group, then the first ``limit`` of them."""
        failures = self.failures
        if not failures:
            return f"all {len(self.results)} runs completed"
        counts: dict[str, list[int]] = {}
        for r in self.results:
            c = counts.setdefault(r.group, [0, 0])
            c[0] += 1
            c[1] += 0 if r.ok else 1
        lines = [f"{len(failures)} of {len(self.results)} runs failed "
                 "(statistics are over the successful runs):"]
        for group, (n, n_failed) in counts.items():
            if n_failed:
                lines.append(f"  {group}: {n_failed} of {n} failed")
        for r in failures[:limit]:
            lines.append(f"  - {r.describe_failure()}")
        if len(failures) > limit:
            lines.append(f"  ... and {len(failures) - limit} more")
        return "\n".join(lines)


# --------------------------------------------------------------------------
# one run, in a worker
# --------------------------------------------------------------------------

def summary_from_record(record: Any) -> dict[str, Any]:
    """The per-run numbers the experiments aggregate, from a run record.

    Recomputed from the record's arrays (``t2biped.sim.summarize``), so a
    saved record gives back exactly the summary the runner kept.
    """
    from ..sim import summarize

    s = summarize(record)
    n = int(record.n_samples)
    return {
        "mzsm": float(s["mzsm"]),
        "min_margin": float(s["min_margin"]),
        "samples_outside": int(s["samples_outside"]),
        "n_samples": n,
        "frac_outside": int(s["samples_outside"]) / n,
        "tipped": bool(s["tipped"]),
        "first_tip_sample": int(s["first_tip_sample"]),
        "min_swing_clearance": float(s["min_swing_clearance"]),
        "fell": bool(s["fell"]),
        "fall_time": float(s["fall_time"]),
        "physical_fall": bool(s["physical_fall"]),
        "max_foot_pitch": float(s["max_foot_pitch"]),
        "completed": bool(s["completed"]),
        "steps_walked": int(s["steps_walked"]),
        "mzsm_per_step": [float(v) for v in s["mzsm_per_step"]],
        "impact_energy_loss": [float(v) for v in s["impact_energy_loss"]],
        "mse": float(s["mse"]),
        "mse_per_joint": [float(v) for v in s["mse_per_joint"]],
        "estimator_recoveries": int(record.meta.get("estimator_recoveries", 0) or 0),
    }


_SAFE = re.compile(r"[^A-Za-z0-9_.+-]")


def run_file_name(spec: RunSpec) -> str:
    """File name of a saved run record: group, noise levels, seed (and the
    replayed estimator), e.g. ``t2flc+srukf_paper__w0.001_v0.001__seed0007.npz``."""
    c = spec.config
    # a short hash of the whole configuration: runs of other invocations
    # (another controller, preset, particle count) never overwrite these
    digest = hashlib.sha1(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:8]
    parts = [_SAFE.sub("_", spec.group or "run"),
             f"w{c.get('process_noise', 'd')}_v{c.get('measurement_noise', 'd')}", f"cfg{digest}"]
    if spec.kind == "replay":
        parts.append(f"replay-{spec.options.get('replay_estimator')}")
    parts.append(f"seed{spec.seed:04d}")
    return _SAFE.sub("_", "__".join(parts)) + ".npz"


def _run_simulate(spec: RunSpec) -> tuple[dict[str, Any], dict[str, float], Any]:
    from ..sim import SimConfig, simulate
    from .timing import estimator_timer

    config = SimConfig.from_dict(dict(spec.config))
    with estimator_timer() as probe:
        t0 = time.perf_counter()
        record = simulate(config, spec.seed)
        total = time.perf_counter() - t0
    timing = {"total_s": total}
    timing.update(probe.timing())
    return summary_from_record(record), timing, record


def _run_replay(spec: RunSpec) -> tuple[dict[str, Any], dict[str, float], Any]:
    from .replay import run_replay

    return run_replay(spec)


_KINDS: dict[str, Callable[[RunSpec], tuple[dict[str, Any], dict[str, float], Any]]] = {
    "simulate": _run_simulate,
    "replay": _run_replay,
}


def run_spec(spec: RunSpec, index: int = 0) -> RunResult:
    """Execute one spec; never raises for a failure of the run itself."""
    from ..errors import SimulationError

    result = RunResult(index=index, spec=spec)
    t0 = time.perf_counter()
    try:
        summary, timing, record = _KINDS[spec.kind](spec)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # noqa: BLE001 - a per-run failure is data, not a crash
        result.error_type = type(exc).__name__
        result.error = str(exc) or repr(exc)
        result.fell = isinstance(exc, SimulationError)
        if not result.fell:
            # An unexpected exception may be a bug: keep where it came from.
            tb = traceback.extract_tb(exc.__traceback__)
            if tb:
                where = tb[-1]
                result.error += f" [at {Path(where.filename).name}:{where.lineno} in {where.name}]"
        result.timing = {"total_s": time.perf_counter() - t0}
        return result
    result.summary, result.timing = summary, timing
    _save(result, record)
    return result


def _save(result: RunResult, record: Any) -> None:
    save_dir = result.spec.options.get("save_dir")
    if save_dir:
        from ..io import save_run

        # A failed save must not lose the run's summary (or the grid's).
        try:
            Path(save_dir).mkdir(parents=True, exist_ok=True)
            result.saved = str(save_run(record, Path(save_dir) / run_file_name(result.spec)))
        except (OSError, ValueError) as exc:
            result.save_error = f"{type(exc).__name__}: {exc}"


def _lockstep_key(spec: RunSpec) -> str | None:
    """Specs with the same key run together in one ``simulate_many`` batch."""
    if spec.kind != "simulate":
        return None
    return json.dumps([spec.config, spec.options], sort_keys=True, default=str)


def _run_lockstep(items: Sequence[tuple[int, RunSpec]]) -> list[RunResult]:
    """Seeds of one configuration stepped together (:func:`t2biped.sim.simulate_many`).

    Same numbers as one ``run_spec`` per seed (the loop is the same code
    at another batch size); a failure of the whole batch (not of a run)
    falls back to running the specs one by one, so every run gets its own
    result or error.
    """
    from ..errors import SimulationError
    from ..sim import SimConfig, simulate_many
    from .timing import estimator_timer

    seeds = [spec.seed for _, spec in items]
    try:
        config = SimConfig.from_dict(dict(items[0][1].config))
        with estimator_timer() as probe:
            t0 = time.perf_counter()
            outcomes = simulate_many(config, seeds, errors="return")
            total = time.perf_counter() - t0
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception:  # noqa: BLE001 - let run_spec give each run its own error
        return [run_spec(spec, index) for index, spec in items]
    estimators = probe.estimators
    results = []
    for b, ((index, spec), outcome) in enumerate(zip(items, outcomes)):
        result = RunResult(index=index, spec=spec, timing={"total_s": total / len(items)})
        if len(estimators) == len(items):
            e = estimators[b]
            result.timing.update(estimator_s=e.predict_s + e.update_s, predict_s=e.predict_s,
                                 update_s=e.update_s, n_predict=float(e.n_predict),
                                 n_update=float(e.n_update))
        if isinstance(outcome, Exception):
            result.error_type, result.error = type(outcome).__name__, str(outcome)
            result.fell = isinstance(outcome, SimulationError)
        else:
            result.summary = summary_from_record(outcome)
            _save(result, outcome)
        results.append(result)
    return results


def _test_hooks(chunk: Sequence[tuple[int, RunSpec]]) -> None:
    """Fault injection for the tests (``test_kill_once``; see :class:`RunSpec`)."""
    for _, spec in chunk:
        marker = spec.options.get("test_kill_once")
        if marker and not os.path.exists(marker):
            Path(marker).write_text(f"killed pid {os.getpid()}\n")
            os.kill(os.getpid(), signal.SIGKILL)


def run_chunk(chunk: Sequence[tuple[int, RunSpec]]) -> list[RunResult]:
    """Execute several specs (the unit of work sent to a worker); consecutive
    simulate-specs of one configuration run in lockstep."""
    _test_hooks(chunk)
    out: list[RunResult] = []
    i = 0
    while i < len(chunk):
        key = _lockstep_key(chunk[i][1])
        j = i + 1
        while key is not None and j < len(chunk) and _lockstep_key(chunk[j][1]) == key:
            j += 1
        if j - i > 1:
            out += _run_lockstep(chunk[i:j])
        else:
            out.append(run_spec(chunk[i][1], chunk[i][0]))
        i = j
    delay = os.environ.get(DELAY_ENV)
    if delay:
        time.sleep(float(delay))
    return out


def _worker_chunk(chunk: Sequence[tuple[int, RunSpec]]) -> list[RunResult]:
    """:func:`run_chunk` in a joblib worker process, which leaves SIGINT to
    the main process (a terminal's Ctrl-C reaches every process of the
    group; the main process stops the workers)."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # pragma: no cover - not the main thread of the worker
        pass
    return run_chunk(chunk)


def _deterministic(spec: RunSpec) -> bool:
    """No random input reaches the run: every seed gives the same summary."""
    if spec.kind != "simulate" or spec.options.get("save_dir"):
        return False
    try:
        from ..sim import SimConfig

        return SimConfig.from_dict(dict(spec.config)).deterministic
    except Exception:  # noqa: BLE001 - a bad config fails in its run, with its message
        return False


def _deduplicate(specs: Sequence[RunSpec]) -> tuple[list[int], dict[int, int]]:
    """Indices to run, and for each skipped index the index whose result it copies."""
    first: dict[str, int] = {}
    copies: dict[int, int] = {}
    to_run = []
    for i, spec in enumerate(specs):
        if _deterministic(spec):
            key = json.dumps([spec.config, spec.kind], sort_keys=True, default=str)
            if key in first:
                copies[i] = first[key]
                continue
            first[key] = i
        to_run.append(i)
    return to_run, copies


# --------------------------------------------------------------------------
# backends
# --------------------------------------------------------------------------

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
    """``(index, spec)`` pairs cut into the tasks sent to workers."""
    if chunk_size is None:
        chunk_size = max(1, min(MAX_CHUNK, math.ceil(len(indexed) / (4 * max(1, n_workers)))))
    indexed = list(indexed)
    return [indexed[i:i + chunk_size] for i in range(0, len(indexed), chunk_size)]


def _progress(total: int, desc: str, enabled: bool | None):
    from tqdm.auto import tqdm

    # enabled=None: show the bar only on a terminal (tqdm's disable=None).
    disable = None if enabled is None else not enabled
    return tqdm(total=total, desc=desc, unit="run", disable=disable, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)


def _iter_serial(chunks):
    for chunk in chunks:
        yield run_chunk(chunk)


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
        stream = parallel(delayed(_worker_chunk)(chunk) for chunk in list(remaining.values()))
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
            stream.close()  # on an interrupt: joblib aborts and stops its workers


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
    from .store import open_store

    all_specs = list(specs)
    for s in all_specs:
        if not isinstance(s, RunSpec):
            raise TypeError(f"run_grid expects RunSpec items, got {type(s).__name__}")
    if resume and store is None:
        raise ValueError("resume needs a results store (store=PATH)")
    to_run, copies = _deduplicate(all_specs) if deduplicate else (list(range(len(all_specs))), {})
    backend = Backend() if backend is None else backend
    t0 = time.perf_counter()
    db, owned = open_store(store)
    results: dict[int, RunResult] = {}
    notes: list[str] = []
    n_workers = backend.n_jobs if backend.kind != "dask" else 1
    guard = _SignalGuard()
    try:
        if resume:
            results.update(db.get({i: all_specs[i] for i in to_run}))
        n_from_store = len(results)
        pending = [(i, all_specs[i]) for i in to_run if i not in results]

        def collect(stream, bar) -> None:
            n_failed = n_fell = 0
            bar.set_postfix(failed=0, fell=0, refresh=False)  # visible from the start
            for chunk_results in stream:
                with guard.critical():  # a signal waits for this commit
                    if db is not None:
                        db.put(chunk_results)
                    for r in chunk_results:
                        results[r.index] = r
                        n_failed += 0 if r.ok else 1
                        n_fell += 1 if (r.ok and r.summary and r.summary.get("fell")) else 0
                bar.set_postfix(failed=n_failed, fell=n_fell, refresh=False)
                bar.update(len(chunk_results))

        with guard:
            try:
                if not pending:  # everything came from the store: no workers to start
                    pass
                elif backend.kind == "dask":
                    with _DaskSession(backend) as session:
                        n_workers = session.n_workers()
                        chunks = _chunks(pending, n_workers, backend.chunk_size)
                        stream = _iter_dask(session, chunks)
                        try:
                            with _progress(len(pending), desc, progress) as bar:
                                collect(stream, bar)
                        except KeyboardInterrupt:
                            _quiet_dask_shutdown(session)
                            raise
                        finally:
                            stream.close()  # cancels the futures not done
                else:
                    chunks = _chunks(pending, n_workers, backend.chunk_size)
                    stream = (_iter_serial(chunks) if n_workers == 1
                              else _iter_joblib(chunks, n_workers, backend.retries, notes))
                    try:
                        with _progress(len(pending), desc, progress) as bar:
                            collect(stream, bar)
                    finally:
                        stream.close()
            except KeyboardInterrupt:
                guard.signame = guard.signame or "SIGINT"
    finally:
        if owned:
            db.close()
    for i, source in copies.items():
        r = results.get(source)
        if r is not None:
            results[i] = RunResult(index=i, spec=all_specs[i],
                                   summary=None if r.summary is None else dict(r.summary), timing={},
                                   error_type=r.error_type, error=r.error, fell=r.fell,
                                   deduplicated=True, transient=r.transient)
    interrupted = guard.signame
    if interrupted is None and len(results) != len(all_specs):  # pragma: no cover
        missing = next(i for i in range(len(all_specs)) if i not in results)
        raise RuntimeError(f"{len(all_specs) - len(results)} runs returned no result "
                           f"(first: {all_specs[missing].describe()})")
    grid = GridResult(results=[results[i] for i in sorted(results)], wall_s=time.perf_counter() - t0,
                      backend=backend.describe(), n_workers=n_workers, n_specs=len(all_specs),
                      interrupted=interrupted, n_from_store=n_from_store, retries=len(notes),
                      retry_notes=notes, store=None if db is None else str(db.path))
    if interrupted is not None and not partial:
        raise GridInterrupted(grid)
    return grid
