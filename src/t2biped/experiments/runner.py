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
grid carries on. Only a failure of the machinery itself (a worker process
killed, a scheduler lost) marks the runs of the affected chunk as failed
(Dask) or stops the grid (joblib).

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
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

__all__ = [
    "RunSpec", "RunResult", "GridResult", "Backend", "run_grid", "run_spec", "run_chunk",
    "summary_from_record", "run_file_name", "MAX_CHUNK", "SUMMARY_KEYS",
]

#: Largest number of runs sent to a worker in one task (about 1 s of work).
MAX_CHUNK = 16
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
    there, file name :func:`run_file_name`), ``replay_estimator``.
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


@dataclass
class GridResult:
    """All results of a grid, in spec order, and how the grid was run."""

    results: list[RunResult]
    wall_s: float
    backend: str
    n_workers: int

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


def run_chunk(chunk: Sequence[tuple[int, RunSpec]]) -> list[RunResult]:
    """Execute several specs (the unit of work sent to a worker); consecutive
    simulate-specs of one configuration run in lockstep."""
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
    return out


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
    ``dask_local``; with either, ``jobs`` must be left None.
    """

    jobs: int | None = None
    scheduler: str | None = None
    dask_local: int | None = None
    chunk_size: int | None = None

    def __post_init__(self) -> None:
        for name in ("jobs", "dask_local", "chunk_size"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"{_option(name)} must be an integer >= 1, got {value!r}")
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


def _chunks(specs: Sequence[RunSpec], n_workers: int,
            chunk_size: int | None) -> list[list[tuple[int, RunSpec]]]:
    if chunk_size is None:
        chunk_size = max(1, min(MAX_CHUNK, math.ceil(len(specs) / (4 * max(1, n_workers)))))
    indexed = list(enumerate(specs))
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


def _iter_joblib(chunks, n_jobs: int):
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=n_jobs, backend="loky", batch_size=1, pre_dispatch="2*n_jobs",
                        return_as="generator_unordered")
    yield from parallel(delayed(run_chunk)(chunk) for chunk in chunks)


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
                yield [RunResult(index=i, spec=s, error_type=type(exc).__name__,
                                 error=f"the Dask task failed: {exc}")
                       for i, s in owner[future.key]]
    finally:
        session.client.cancel([f for f in futures if not f.done()])


def run_grid(specs: Iterable[RunSpec], backend: Backend | None = None, *,
             progress: bool | None = None, desc: str = "runs", deduplicate: bool = True) -> GridResult:
    """Run every spec on ``backend``; results in spec order.

    ``progress``: True shows a tqdm bar on stderr, False hides it, None
    (default) shows it only when stderr is a terminal. ``deduplicate``: a
    deterministic configuration (no noise reaches it; ``SimConfig.deterministic``)
    runs for its first seed only; the other seeds get a copy of that result
    marked ``deduplicated`` (not with ``save_dir``, where every record is
    written).
    """
    all_specs = list(specs)
    for s in all_specs:
        if not isinstance(s, RunSpec):
            raise TypeError(f"run_grid expects RunSpec items, got {type(s).__name__}")
    to_run, copies = _deduplicate(all_specs) if deduplicate else (list(range(len(all_specs))), {})
    specs = [all_specs[i] for i in to_run]
    backend = Backend() if backend is None else backend
    results: list[RunResult | None] = [None] * len(specs)
    t0 = time.perf_counter()

    def collect(stream, bar) -> None:
        n_failed = 0
        for chunk_results in stream:
            for r in chunk_results:
                results[r.index] = r
                n_failed += 0 if r.ok else 1
            bar.update(len(chunk_results))
            if n_failed:
                bar.set_postfix(failed=n_failed, refresh=False)

    if backend.kind == "dask":
        with _DaskSession(backend) as session:
            n_workers = session.n_workers()
            chunks = _chunks(specs, n_workers, backend.chunk_size)
            with _progress(len(specs), desc, progress) as bar:
                collect(_iter_dask(session, chunks), bar)
    else:
        n_workers = backend.n_jobs
        chunks = _chunks(specs, n_workers, backend.chunk_size)
        stream = _iter_serial(chunks) if n_workers == 1 else _iter_joblib(chunks, n_workers)
        with _progress(len(specs), desc, progress) as bar:
            collect(stream, bar)
    missing = [i for i, r in enumerate(results) if r is None]
    if missing:  # pragma: no cover - every backend yields every chunk
        raise RuntimeError(f"{len(missing)} runs returned no result (first: {specs[missing[0]].describe()})")
    full: list[RunResult | None] = [None] * len(all_specs)
    for position, i in enumerate(to_run):
        r = results[position]
        r.index = i  # type: ignore[union-attr]
        full[i] = r
    for i, source in copies.items():
        r = full[source]
        full[i] = RunResult(index=i, spec=all_specs[i], summary=None if r.summary is None else dict(r.summary),
                            timing={}, error_type=r.error_type, error=r.error, fell=r.fell, deduplicated=True)
    return GridResult(results=full, wall_s=time.perf_counter() - t0,  # type: ignore[arg-type]
                      backend=backend.describe(), n_workers=n_workers)
