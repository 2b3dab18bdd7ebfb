"""Runs of a Monte Carlo grid: what a run is (:class:`RunSpec`), what it left
(:class:`RunResult`, :class:`GridResult`), and how a worker executes a chunk
of them (one at a time, or seeds of one configuration in lockstep). See
:mod:`.runner` for the grid as a whole.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .summary import SUMMARY_KEYS, summary_from_record

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

__all__ = ["RunSpec", "RunResult", "GridResult", "GridInterrupted", "run_spec", "run_chunk",
           "summary_from_record", "run_file_name", "MAX_CHUNK", "SUMMARY_KEYS", "DEFAULT_RETRIES"]

#: Largest number of runs sent to a worker in one task (one lockstep batch of one
#: configuration's seeds: about 2 s of CPU at 64). Chosen by measurement: per-run CPU time of
#: a T2FLC + SRUKF lockstep batch against B = 1 is 0.51x at B = 4, 0.42x at 8, 0.38x at 16,
#: 0.36x at 32, 0.35x at 64 (one BLAS thread, median of 3 interleaved rounds, 2-core machine
#: under load; docs/results.md "The grid's batches"): past 64 there is little left.
MAX_CHUNK = 64
#: Resubmissions of unfinished chunks after joblib/loky workers died, per grid.
DEFAULT_RETRIES = 2
#: Environment variable (testing aid): seconds every chunk sleeps before it
#: returns, in whichever process runs it, so that a test can interrupt a grid
#: midway. Never changes a number.
DELAY_ENV = "T2BIPED_TEST_CHUNK_DELAY_S"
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
        if "plant" in c:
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
    ``store_fault``: when a commit to the store failed twice and stopped
    the grid, its cause in words (``"disk full"``, ``"locked by PID 12"``...),
    with the full message in ``store_fault_message`` and the exit status
    the CLI gives in ``store_fault_status`` (75 retryable, 2 the user's to fix);
    ``results`` then holds the committed runs only.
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
    store_fault: str | None = None
    store_fault_message: str | None = None
    store_fault_status: int | None = None

    def __post_init__(self) -> None:
        if self.n_specs < 0:
            self.n_specs = len(self.results)

    @property
    def partial(self) -> bool:
        """Some specs have no result (the grid was interrupted or its store failed)."""
        return len(self.results) < self.n_specs

    def partial_line(self) -> str:
        """'PARTIAL: k of n runs ...' for the top of a table, '' when complete."""
        if not self.partial:
            return ""
        why = (f" (interrupted by {self.interrupted})" if self.interrupted else
               f" (stopped: results store {self.store_fault})" if self.store_fault else "")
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
        record = simulate(config, spec.seed, estimator_wrapper=probe.wrap)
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
        from ..records.run_files import save_run

        # A failed save must not lose the run's summary (or the grid's).
        try:
            Path(save_dir).mkdir(parents=True, exist_ok=True)
            result.saved = str(save_run(record, Path(save_dir) / run_file_name(result.spec)))
        except (OSError, ValueError) as exc:
            result.save_error = f"{type(exc).__name__}: {exc}"


def _lockstep_key(spec: RunSpec) -> str | None:
    """Specs with the same key run together in one lockstep batch (:func:`~t2biped.loop.lockstep.simulate_runs`):
    the same configuration but for its noise levels and reading
    (:data:`~t2biped.loop.lockstep.RUN_NOISE_FIELDS`), and the same options."""
    if spec.kind != "simulate":
        return None
    shared = {name: value for name, value in spec.config.items() if name not in _RUN_NOISE_FIELDS}
    return json.dumps([shared, spec.options], sort_keys=True, default=str)


#: :data:`t2biped.loop.lockstep.RUN_NOISE_FIELDS`, here without importing the loop (the command line
#: imports this module to build its parsers); ``tests/test_experiments_chunks.py`` checks they agree.
_RUN_NOISE_FIELDS = frozenset(("process_noise", "process_noise_rates", "process_noise_torque", "measurement_noise",
                               "process_noise_on"))


def _run_lockstep(items: Sequence[tuple[int, RunSpec]]) -> list[RunResult]:
    """Seeds, noise levels and readings of one configuration stepped together
    (:func:`t2biped.sim.simulate_runs`).

    Same numbers as one ``run_spec`` per seed (the loop is the same code
    at another batch size); a failure of the whole batch (not of a run)
    falls back to running the specs one by one, so every run gets its own
    result or error.
    """
    from ..errors import SimulationError
    from ..sim import SimConfig, simulate_runs
    from .timing import estimator_timer

    seeds = [spec.seed for _, spec in items]
    try:
        parsed: dict[str, Any] = {}  # a grid repeats each configuration over its seeds: parse it once
        configs = []
        for _, spec in items:
            text = json.dumps(spec.config, sort_keys=True, default=str)
            if text not in parsed:
                parsed[text] = SimConfig.from_dict(dict(spec.config))
            configs.append(parsed[text])
        with estimator_timer() as probe:
            t0 = time.perf_counter()
            outcomes = simulate_runs(configs, seeds, errors="return", estimator_wrapper=probe.wrap)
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


def _dedup_key(spec: RunSpec) -> str | None:
    """The key under which deterministic specs share one run (None: the spec runs itself).

    A deterministic configuration (no random input reaches it) gives every seed the same
    record, so the seed leaves the key. So does the noise reading, where the configuration
    has no process noise on the rigid plant (:func:`_reading_free`).
    """
    if spec.kind != "simulate" or spec.options.get("save_dir"):
        return None
    text = json.dumps(dict(spec.config), sort_keys=True, default=str)
    if text not in _DEDUP_KEYS:  # a grid repeats each configuration over its seeds: parse it once
        _DEDUP_KEYS[text] = _config_dedup_key(spec.config)
    return _DEDUP_KEYS[text]


#: The configuration's JSON -> its :func:`_dedup_key` (a config's key does not depend on the seed).
_DEDUP_KEYS: dict[str, str | None] = {}


def _config_dedup_key(spec_config: Mapping[str, Any]) -> str | None:
    try:
        from ..sim import SimConfig

        config = SimConfig.from_dict(dict(spec_config))
    except Exception:  # noqa: BLE001 - a bad config fails in its run, with its message
        return None
    if not config.deterministic:
        return None
    key = dict(spec_config)
    if _reading_free(config):
        key.pop("process_noise_on", None)
    return json.dumps([key, "simulate"], sort_keys=True, default=str)


def _reading_free(config: Any) -> bool:
    """Whether the noise reading cannot enter a run: zero process noise (angles, rates, the
    torque reading's own variance), the rigid plant, and the Figure 2 loop (not a gait with a
    walk of its own). Each reading then adds exact zeros (the ``state`` reading's w = 0 * draws,
    the ``torque`` reading's disturbance 0 * draws) and the filters assume the same Q (the
    noise floor: the torque reading's G 0 G^T is zero); ``tests/test_experiments_chunks.py``
    compares the records of the three readings."""
    from ..loop.registry import gait_kind, plant_kind

    return (plant_kind(config.plant).exact_zero_noise and not gait_kind(config.gait_name).walk_loop
            and config.process_noise == 0 and config.rate_noise == 0 and not config.process_noise_torque)


def _deduplicate(specs: Sequence[RunSpec]) -> tuple[list[int], dict[int, int]]:
    """Indices to run, and for each skipped index the index whose result it copies."""
    first: dict[str, int] = {}
    copies: dict[int, int] = {}
    to_run = []
    for i, spec in enumerate(specs):
        key = _dedup_key(spec)
        if key is not None:
            if key in first:
                copies[i] = first[key]
                continue
            first[key] = i
        to_run.append(i)
    return to_run, copies


# --------------------------------------------------------------------------
# backends
# --------------------------------------------------------------------------
