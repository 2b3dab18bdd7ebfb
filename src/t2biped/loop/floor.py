"""``t2biped bench floor``: the loop's CPU time over its ABA floor, counted and priced in one run.

A run of the loop cannot be cheaper than the articulated-body evaluations
it makes. This benchmark counts them and prices them on this machine, in
the same process, and reports the ratio

    loop CPU time / (ABA evaluations x the price of one evaluation).

Counting (no estimates): :class:`AbaCounter` wraps ``pin.abaInParallel``,
``pin.aba`` and ``pin.computeABADerivatives`` for one counted pass, and
records every call: one evaluation per state (column) of a batched call,
attributed to its source by the ``ModelPool`` it was given (the filter's
process model, the plant's) and by the loop stage it happened in (the
filter's update, predict and exchange; the look-ahead; the plant step,
with the believed ZMP's acceleration: one batched call on its own pool, or
single ``pin.aba`` calls). The counted pass is not timed; the timed passes
run the same code unwrapped.

Pricing: ``pin.abaInParallel`` (one thread, a ``ModelPool`` of the same
model) at every batch size the counted pass used, and ``pin.aba`` single;
the floor is the sum over the counted calls of their size's price per
state. Prices and loop times are measured in interleaved rounds with
``time.process_time`` (CPU time of this process: the other users of a
shared machine do not enter it) and one BLAS thread. Each timed round is
priced on either side of it (the prices measured just before and just
after), and the ratio reported is the median of the rounds' ratios, with
their range: a shared machine's speed drifts over seconds, and a ratio of
medians taken minutes apart moved by 30 % between two runs of one commit.
A second measure beside it, from an extra pass per round: the pass's CPU
time over the CPU time it spent inside ABA (:class:`AbaTimer`), both from
that one pass, so the machine's speed cancels. It prices the evaluations
as they ran, cold caches included (3 % dearer than the pricer's over the
grid, 12 % on the plant's 31-state calls), so it reads lower than the
priced ratio; the targets are judged on the priced one.

Two workloads: a T2FLC + SRUKF lockstep batch of ``B`` = 16 runs (the
default :class:`~t2biped.loop.config.SimConfig`, paper noise) and Table 3's grid
(:func:`~t2biped.experiments.table3.table3_specs` over
:func:`~t2biped.experiments.configs.table3_configs`, both noise levels,
the three readings, ``grid_seeds`` seeds) run serially by
:func:`~t2biped.experiments.runner.run_grid`. The report's format is
:mod:`t2biped.loop.floor_report`.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any, Sequence

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

from ..benchmarks.machine import describe
from ..choices import NOISE_READINGS
from ..control.joint import feedforward_torques
from ..experiments.configs import PAPER_NOISE, table3_configs
from ..experiments.runner import Backend, run_grid
from ..experiments.runs import _deduplicate
from ..experiments.table3 import table3_specs
from .config import SimConfig
from .floor_report import format_report
from .lockstep import _setup, build_parts, build_stages, initial_state, run_stages, simulate_many

__all__ = ["AbaCounter", "AbaTimer", "count_batch", "price_aba", "run_benchmark", "format_report", "TARGET_RUN",
           "TARGET_GRID"]

#: The issue's targets: a T2FLC + SRUKF run at <= 1.3x its ABA floor, the grid at <= 1.5x.
TARGET_RUN = 1.3
TARGET_GRID = 1.5


#: The Pinocchio functions that evaluate ABA, which the counting and timing wrappers replace.
_ABA_FUNCTIONS = ("abaInParallel", "aba", "computeABADerivatives")


class _AbaPatch:
    """Context manager replacing :data:`_ABA_FUNCTIONS` on ``pin`` by ``self._wrap(name, fn)`` while it
    is entered, and putting the originals back on exit."""

    _saved: dict[str, Any]

    def _wrap(self, name: str, fn: Any) -> Any:
        raise NotImplementedError

    def __enter__(self):
        self._saved = {name: getattr(pin, name) for name in _ABA_FUNCTIONS}
        for name, fn in self._saved.items():
            setattr(pin, name, self._wrap(name, fn))
        return self

    def __exit__(self, *exc: Any) -> None:
        for name, fn in self._saved.items():
            setattr(pin, name, fn)


class AbaCounter(_AbaPatch):
    """Context manager counting ABA evaluations (one per state) while it is entered.

    ``parallel[(source, size)]``: ``pin.abaInParallel`` calls of ``size``
    states, ``source`` the name given to its pool in ``pools`` (else
    ``"other"``); ``single`` / ``derivatives``: ``pin.aba`` /
    ``pin.computeABADerivatives`` calls. ``stage`` (set by the caller) tags
    each count with the loop stage it happened in (``by_stage``).
    """

    def __init__(self, pools: dict[int, str] | None = None) -> None:
        self.pools = {} if pools is None else pools
        self.parallel: Counter = Counter()
        self.single = 0
        self.derivatives = 0
        self.stage = "outside the stages"
        self.by_stage: Counter = Counter()

    def _wrap(self, name: str, fn: Any) -> Any:
        if name == "abaInParallel":
            def aba_in_parallel(threads, pool, q, *args):
                size = int(np.shape(q)[1]) if np.ndim(q) == 2 else 1
                self.parallel[(self.pools.get(id(pool), "other"), size)] += 1
                self.by_stage[(self.stage, self.pools.get(id(pool), "other"))] += size
                return fn(threads, pool, q, *args)
            return aba_in_parallel

        def one(*args, **kwargs):
            if name == "aba":
                self.single += 1
            else:
                self.derivatives += 1
            self.by_stage[(self.stage, f"pin.{name}")] += 1
            return fn(*args, **kwargs)
        return one

    @property
    def sizes(self) -> Counter:
        """Batch size -> number of ``abaInParallel`` calls of that size (all sources)."""
        out: Counter = Counter()
        for (_, size), n in self.parallel.items():
            out[size] += n
        return out

    @property
    def total(self) -> int:
        """Every ABA evaluation counted (states of batched calls, single calls, derivative calls)."""
        return sum(size * n for size, n in self.sizes.items()) + self.single + self.derivatives


class AbaTimer(_AbaPatch):
    """Context manager adding up the CPU time spent inside ``pin.abaInParallel``, ``pin.aba`` and
    ``pin.computeABADerivatives`` while it is entered (``seconds``): the ABA evaluations a pass
    makes, priced in that very pass (its states, its caches, the machine's speed of that moment)."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def _wrap(self, name: str, fn: Any) -> Any:
        clock = time.process_time

        def call(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += clock() - t0
        return call


def _in_pass_ratio(run: Any) -> float:
    """CPU time of ``run()`` over the CPU time it spent in ABA (both measured in one pass)."""
    with AbaTimer() as timer:
        t0 = time.process_time()
        run()
        total = time.process_time() - t0
    return total / timer.seconds


class _Tagged:
    """A stage that tells the counter its name while it runs."""

    def __init__(self, stage: Any, counter: AbaCounter) -> None:
        self.stage, self.counter, self.name = stage, counter, type(stage).__name__

    def __call__(self, k: int, state: Any) -> None:
        self.counter.stage = self.name
        try:
            self.stage(k, state)
        finally:
            self.counter.stage = "outside the stages"


#: Loop stage -> the source its counts belong to (the filter's steps are three stages).
_FILTER_STAGES = ("Estimate", "Predict", "Exchange")


def count_batch(config: Any, seeds: Sequence[int]) -> dict[str, Any]:
    """One counted lockstep batch: the ABA evaluations by source, and the counters they must equal.

    Returns ``sources`` (filter, look-ahead, plant, believed ZMP, single pin.aba, other:
    evaluations), ``sizes`` (batch size -> calls), ``run_samples`` (samples
    summed over the runs), and the independent counts of the objects
    themselves: ``process_n_aba`` (the filter's and look-ahead's
    :class:`~t2biped.dynamics.process.BipedProcess`), ``plant_n_aba`` (the plant's).
    """

    seeds = list(seeds)
    parts = build_parts(config, seeds)
    pools = {}
    if getattr(parts.process, "_pool", None) is not None:
        pools[id(parts.process._pool)] = "process"
    plant_processes = [g[1] for g in getattr(parts.plant, "_groups", [])]
    for proc in plant_processes:
        if getattr(proc, "_pool", None) is not None:
            pools[id(proc._pool)] = "plant"
    state = initial_state(parts, seeds)
    sample, passage = build_stages(parts)
    for stage in sample:
        if getattr(stage, "pool", None) is not None:  # the plant step's batched believed-ZMP ABA
            pools[id(stage.pool)] = "believed ZMP"
    with AbaCounter(pools) as counter:
        run_stages(state, [_Tagged(s, counter) for s in sample], [_Tagged(s, counter) for s in passage],
                   parts.plan.t.shape[0])
    sources: Counter = Counter()
    for (stage, kind), n in counter.by_stage.items():
        if kind == "process" and stage in _FILTER_STAGES:
            sources["filter"] += n
        elif kind == "process" and stage == "LookAhead":
            sources["look-ahead"] += n
        elif kind in ("plant", "believed ZMP"):
            sources[kind] += n
        elif kind == "pin.aba":
            sources["single pin.aba"] += n
        elif kind == "pin.computeABADerivatives":
            sources["filter" if stage in _FILTER_STAGES else "other"] += n
        else:
            sources["other"] += n
    return {"sources": dict(sources), "total": counter.total, "sizes": dict(counter.sizes),
            "single": counter.single, "derivatives": counter.derivatives,
            "run_samples": int(sum(run.n_samples for run in state.runs)), "n_runs": len(seeds),
            "process_n_aba": int(parts.process.n_aba_calls),
            "plant_n_aba": int(sum(p.n_aba_calls for p in plant_processes))}


def _grid_specs(n_seeds: int, configs: Sequence[Any] | None) -> list:

    configs = table3_configs() if configs is None else list(configs)
    return table3_specs(configs, [0.0, PAPER_NOISE], range(n_seeds), readings=NOISE_READINGS)


def _run_grid(specs: list) -> Any:

    return run_grid(specs, Backend(jobs=1), progress=False)


def count_grid(specs: list) -> dict[str, Any]:
    """Every ABA evaluation of Table 3's grid run serially (``run_grid``), counted."""

    with AbaCounter() as counter:
        _run_grid(specs)
    return {"total": counter.total, "sizes": dict(counter.sizes), "single": counter.single,
            "derivatives": counter.derivatives, "n_specs": len(specs),
            "n_run": len(_deduplicate(specs)[0])}


class _Pricer:
    """Per-state CPU prices of ``abaInParallel`` at given sizes, ``pin.aba`` and its derivatives."""

    def __init__(self, model: pin.Model, states: np.ndarray, tau: np.ndarray) -> None:
        self.model, self.data = model, model.createData()
        self.pool = pin.ModelPool(model, 1)
        self.states, self.tau = states, tau

    def parallel(self, size: int, min_states: int = 4000) -> float:
        reps = max(3, -(-min_states // size))
        rows = np.arange(size) % self.states.shape[0]
        q = np.ascontiguousarray(self.states[rows, :6])
        v = np.ascontiguousarray(self.states[rows, 6:])
        tau = np.ascontiguousarray(self.tau[rows])
        out = np.empty((size, 6))
        fn, pool = pin.abaInParallel, self.pool
        t0 = time.process_time()
        for _ in range(reps):
            fn(1, pool, q.T, v.T, tau.T, out.T)
        return (time.process_time() - t0) / (reps * size)

    def single(self, n: int = 4000) -> float:
        fn, model, data = pin.aba, self.model, self.data
        m = self.states.shape[0]
        qs = [np.ascontiguousarray(s[:6]) for s in self.states]
        vs = [np.ascontiguousarray(s[6:]) for s in self.states]
        ts = [np.ascontiguousarray(t) for t in self.tau]
        t0 = time.process_time()
        for i in range(n):
            j = i % m
            fn(model, data, qs[j], vs[j], ts[j])
        return (time.process_time() - t0) / n

    def derivatives(self, n: int = 1000) -> float:
        fn, model, data = pin.computeABADerivatives, self.model, self.data
        m = self.states.shape[0]
        t0 = time.process_time()
        for i in range(n):
            s = self.states[i % m]
            fn(model, data, s[:6], s[6:], self.tau[i % m])
        return (time.process_time() - t0) / n


def price_aba(sizes: Sequence[int], rounds: int = 3) -> dict[str, Any]:
    """Median per-state CPU prices (s) on this machine: ``parallel[size]``, ``single``, ``derivatives``."""
    pricer = _pricer()
    samples: dict[Any, list[float]] = {}
    for _ in range(rounds):
        _price_round(pricer, sizes, samples)
    return _medians(samples)


def _pricer() -> _Pricer:

    config = SimConfig()
    model, plan = _setup(config.biped, config.gait_name, config.gait)
    rng = np.random.default_rng(0)
    states = np.concatenate([plan.q, plan.qd], axis=1)
    states = states + 0.03 * rng.standard_normal(states.shape)  # sigma-point-like spread about the gait
    tau = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    return _Pricer(model, states, tau)


def _price_round(pricer: _Pricer, sizes: Sequence[int], samples: dict) -> None:
    for size in sorted(set(int(s) for s in sizes)):
        samples.setdefault(("parallel", size), []).append(pricer.parallel(size))
    samples.setdefault("single", []).append(pricer.single())
    samples.setdefault("derivatives", []).append(pricer.derivatives())


def _medians(samples: dict) -> dict[str, Any]:
    parallel = {key[1]: float(np.median(v)) for key, v in samples.items() if isinstance(key, tuple)}
    return {"parallel": parallel, "single": float(np.median(samples["single"])),
            "derivatives": float(np.median(samples["derivatives"]))}


def floor_seconds(count: dict[str, Any], prices: dict[str, Any]) -> float:
    """The ABA floor (s) of a counted workload at the given per-state prices."""
    batched = sum(size * n * prices["parallel"][size] for size, n in count["sizes"].items())
    return batched + count["single"] * prices["single"] + count["derivatives"] * prices["derivatives"]


def run_benchmark(n_runs: int = 16, rounds: int = 5, grid_seeds: int = 10, grid_rounds: int = 3,
                  grid_configs: Sequence[Any] | None = None, config: Any = None,
                  grid: bool = True) -> dict[str, Any]:
    """Count, price and time both workloads (module docstring); a dict for :func:`format_report`."""


    config = SimConfig() if config is None else config
    seeds = list(range(n_runs))
    with threadpool_limits(limits=1):
        batch = count_batch(config, seeds)
        specs = _grid_specs(grid_seeds, grid_configs) if grid else []
        grid_count = count_grid(specs) if grid else None
        sizes = set(batch["sizes"]) | (set(grid_count["sizes"]) if grid_count else set())
        pricer = _pricer()
        simulate_many(config, seeds, errors="return")  # warm-up (caches, the plan)
        samples: dict[Any, list[float]] = {}
        loop_s: list[float] = []
        grid_s: list[float] = []
        loop_ratios: list[float] = []
        grid_ratios: list[float] = []
        loop_in_pass: list[float] = []
        grid_in_pass: list[float] = []
        before: dict[Any, list[float]] = {}
        _price_round(pricer, sorted(sizes), before)
        for r in range(max(rounds, grid_rounds if grid else 0)):
            if r < rounds:
                t0 = time.process_time()
                simulate_many(config, seeds, errors="return")
                loop_s.append(time.process_time() - t0)
            if grid and r < grid_rounds:
                t0 = time.process_time()
                _run_grid(specs)
                grid_s.append(time.process_time() - t0)
            after: dict[Any, list[float]] = {}
            _price_round(pricer, sorted(sizes), after)
            # this round's floor at the prices measured on either side of it: the machine's speed
            # drifts over seconds, and a round is compared with its own neighbourhood
            bracket = _medians({key: before[key] + after[key] for key in after})
            if r < rounds:
                loop_ratios.append(loop_s[-1] / floor_seconds(batch, bracket))
            if grid and r < grid_rounds:
                grid_ratios.append(grid_s[-1] / floor_seconds(grid_count, bracket))
            for key, values in after.items():
                samples.setdefault(key, []).extend(values)
            if r < rounds:
                loop_in_pass.append(_in_pass_ratio(lambda: simulate_many(config, seeds, errors="return")))
            if grid and r < grid_rounds:
                grid_in_pass.append(_in_pass_ratio(lambda: _run_grid(specs)))
            before = {}
            _price_round(pricer, sorted(sizes), before)  # the next round's "before", just before it
    prices = _medians(samples)
    out: dict[str, Any] = {
        "config": {"controller": config.controller, "estimator": config.estimator, "preset": config.preset,
                   "reading": config.process_noise_on, "noise": config.process_noise},
        "prices": prices, "rounds": rounds, "grid_rounds": grid_rounds if grid else 0, "machine": describe(),
        "batch": dict(batch, loop_s=float(np.median(loop_s)), loop_s_all=loop_s,
                      floor_s=floor_seconds(batch, prices), ratios=loop_ratios,
                      ratio=float(np.median(loop_ratios)), in_pass=loop_in_pass),
    }
    if grid:
        out["grid"] = dict(grid_count, seeds=grid_seeds, loop_s=float(np.median(grid_s)), loop_s_all=grid_s,
                           floor_s=floor_seconds(grid_count, prices), ratios=grid_ratios,
                           ratio=float(np.median(grid_ratios)), in_pass=grid_in_pass)
    out["targets"] = {"run": TARGET_RUN, "grid": TARGET_GRID}
    return out
