"""Throughput of the Monte Carlo runner against the number of workers.

``t2biped bench runner``: the same grid (the Table 3 configurations at both
noise levels, ``n_seeds`` seeds: 20 runs per seed) run with 1 worker
(serially in this process: the baseline has no inter-process overhead to
hide) and with N worker processes (joblib/loky), in one invocation, on one
machine. The pool is started and its workers have imported the simulator
before the clock starts (a warm-up grid), so the ratio measures throughput,
not start-up. Reports wall time, runs per second, the speed-up over the
first worker count and whether every run's summary is identical across
worker counts (it must be). Two grid sizes: 10 seeds (200 runs), the size
the scaling target was set on, and :data:`THROUGHPUT_SEEDS` seeds. On a
machine where the 10-seed grid takes a second serially, its 10 chunks
(one per configuration, the two filtered ones ten times the others) leave
one worker idle at the end and the dispatch weighs as much as the work
(1.28x to 1.52x on 2 cores, against 1.98x at 40 seeds on the same
machine); the larger grid measures the throughput the docstring promises.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any, Sequence

from ..benchmarks.machine import describe
from ..sim import SimConfig
from ..tuning.objective import Objective
from ..tuning.params import ParamSpace
from .configs import PAPER_NOISE, table3_configs
from .runner import Backend, RunSpec, run_grid
from .table3 import table3_specs
from .walk import walk_specs

__all__ = ["run_scaling_benchmark", "run_benchmark", "format_report", "THROUGHPUT_SEEDS"]

#: Seeds of ``bench runner``'s second, larger scaling grid (20 runs per seed).
THROUGHPUT_SEEDS = 40


def _warm_up(backend: Backend) -> None:
    n = 2 * backend.n_jobs
    specs = [RunSpec({"controller": "ctc", "estimator": "none", "process_noise": 0.0,
                      "measurement_noise": 0.0}, s, group="warm-up") for s in range(n)]
    run_grid(specs, Backend(jobs=backend.jobs, chunk_size=1), progress=False)


def run_scaling_benchmark(workers: Sequence[int] = (1, 2), n_seeds: int = 10, *,
                          noises: Sequence[float] = (0.0, PAPER_NOISE),
                          presets: Sequence[str] = ("paper", "calibrated"),
                          progress: bool | None = False) -> dict[str, Any]:
    """Time the same grid at each worker count; returns a dict (see module doc)."""
    workers = [int(w) for w in workers]
    if not workers or any(w < 1 for w in workers):
        raise ValueError(f"worker counts must be integers >= 1, got {list(workers)}")
    if n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {n_seeds}")
    specs = table3_specs(table3_configs(presets), [float(n) for n in noises], range(n_seeds))
    rows = []
    reference = None
    identical = True
    for w in workers:
        backend = Backend(jobs=w)
        _warm_up(backend)
        t0 = time.perf_counter()
        grid = run_grid(specs, backend, progress=progress, desc=f"{w} worker(s)")
        wall = time.perf_counter() - t0
        summaries = grid.summaries()
        if reference is None:
            reference = summaries
        elif summaries != reference:
            identical = False
        cpu = sum(r.timing.get("total_s", 0.0) for r in grid.results)
        rows.append({"workers": w, "backend": backend.describe(), "wall_s": wall,
                     "runs_per_s": len(specs) / wall, "run_cpu_s": cpu, "n_failed": len(grid.failures)})
    base = rows[0]["runs_per_s"]
    for row in rows:
        row["speedup"] = row["runs_per_s"] / base
    return {"n_runs": len(specs), "n_seeds": n_seeds, "cpu_count": os.cpu_count(),
            "machine": f"{describe()}; {platform.system()}",
            "rows": rows, "identical_summaries": identical,
            "grid": f"Table 3 configurations x {len(noises)} noise levels x {n_seeds} seeds"}


def run_lockstep_benchmark(n_seeds: int = 10, *, readings: Sequence[str] = ("model", "state", "torque"),
                           progress: bool | None = False) -> dict[str, Any]:
    """What users wait for, serially in one process (ratios in the same run):

    * the Table 3 grid (every configuration, both noise levels, the given
      readings, ``n_seeds`` seeds) run the per-run way (one ``simulate`` per
      run: ``chunk_size=1``, no deduplication) and the lockstep way (seeds of
      a configuration batched, deterministic cells run once), with equal
      summaries required;
    * a 10-step walking grid cell (every configuration, paper noise, the
      ``model`` reading, rigid and MuJoCo), as runs per second;
    * one tuning evaluation (the objective of ``t2biped tune``: 4 seeds of
      T2FLC + SRUKF, paper noise).
    """

    specs = table3_specs(table3_configs(), [0.0, PAPER_NOISE], range(n_seeds), readings=readings)
    serial = Backend(jobs=1)
    _warm_up(serial)
    t0 = time.perf_counter()
    per_run = run_grid(specs, Backend(jobs=1, chunk_size=1), progress=progress, deduplicate=False)
    t_per_run = time.perf_counter() - t0
    t0 = time.perf_counter()
    lockstep = run_grid(specs, serial, progress=progress)
    t_lockstep = time.perf_counter() - t0
    walk = walk_specs(table3_configs(), range(n_seeds), steps=10, noise=PAPER_NOISE, readings=("model",),
                      plants=("rigid", "mujoco"))
    t0 = time.perf_counter()
    run_grid(walk, serial, progress=progress)
    t_walk = time.perf_counter() - t0
    objective = Objective(SimConfig(preset="calibrated"), list(range(4)), kind="t2",
                          space=ParamSpace("calibrated", kind="t2"))
    theta = objective.space.encode("calibrated")
    objective(theta)  # warm-up
    t0 = time.perf_counter()
    objective(theta)
    t_eval = time.perf_counter() - t0
    return {"n_runs": len(specs), "per_run_s": t_per_run, "lockstep_s": t_lockstep,
            "speedup": t_per_run / t_lockstep, "identical": per_run.summaries() == lockstep.summaries(),
            "walk_runs": len(walk), "walk_s": t_walk, "tune_eval_s": t_eval}


def run_benchmark() -> dict[str, Any]:
    """``t2biped bench runner``: worker scaling and the lockstep runner."""
    return {"scaling": run_scaling_benchmark(), "scaling_large": run_scaling_benchmark(n_seeds=THROUGHPUT_SEEDS),
            "lockstep": run_lockstep_benchmark()}


def format_report(result: dict[str, Any]) -> str:
    if "scaling" in result:
        lock = result["lockstep"]
        full = 100 / 10 * lock["walk_s"] * 2 / 2  # x 10 seeds -> 100, 2 readings, 2 cores
        return "\n".join([
            format_report(result["scaling"]), "",
            *([format_report(result["scaling_large"]), ""] if "scaling_large" in result else []),
            f"lockstep runner, serial, Table 3 grid of {lock['n_runs']} runs (3 readings):",
            f"  per-run path {lock['per_run_s']:.1f} s, lockstep + deduplicated {lock['lockstep_s']:.1f} s: "
            f"{lock['speedup']:.1f}x (target >= 8x); summaries identical: {'yes' if lock['identical'] else 'NO'}",
            f"  10-step walk grid cell, {lock['walk_runs']} runs (1 reading, 2 plants): {lock['walk_s']:.1f} s "
            f"serial; the 100-seed, 2-reading grid on 2 cores would take ~{full:.0f} s (target < 600 s)",
            f"  one tuning evaluation (4 seeds, T2FLC + SRUKF, paper noise): {lock['tune_eval_s']:.2f} s"])
    lines = [f"runner scaling: {result['grid']} = {result['n_runs']} runs", f"  machine: {result['machine']}",
             f"{'workers':>7}  {'wall (s)':>9}  {'runs/s':>8}  {'speed-up':>8}  {'failed':>6}  backend"]
    for row in result["rows"]:
        lines.append(f"{row['workers']:>7}  {row['wall_s']:>9.2f}  {row['runs_per_s']:>8.1f}  "
                     f"{row['speedup']:>7.2f}x  {row['n_failed']:>6}  {row['backend']}")
    lines.append("summaries identical across worker counts: "
                 + ("yes" if result["identical_summaries"] else "NO (a bug: runs must not depend on the backend)"))
    lines.append("(failed = runs where the simulated robot fell; they are part of the workload)")
    return "\n".join(lines)
