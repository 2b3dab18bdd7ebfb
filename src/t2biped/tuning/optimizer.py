r"""Differential evolution with a fixed budget, determinism and stop-and-resume.

Built on scipy's solver object
``scipy.optimize._differentialevolution.DifferentialEvolutionSolver`` (the
engine of :func:`scipy.optimize.differential_evolution`, Storn & Price
1997), stepped one generation at a time with ``next(solver)``, always with
``updating='deferred'`` (the whole trial population is built, mapped, then
selected: the map may run it in parallel) and ``polish=False``.

Budget
------
With D parameters and ``popsize`` p, the population has
:math:`N_P = \max(5, pD)` members (scipy's rule). The first generation
evaluates the initial population and one trial population; every further
generation one trial population. A budget of N evaluations runs

.. math:: G = \lfloor N / N_P \rfloor - 1 \quad\text{generations,}\qquad
          n_{\mathrm{fev}} = N_P (G + 1) \le N

evaluations (N >= 2 N_P is required). DE's own convergence test (``tol``)
is not used: the run always spends its budget, so its cost is known in
advance and a resumed run stops where an uninterrupted one does.

Determinism
-----------
Every random number comes from ``numpy.random.default_rng(seed)``, the
solver's generator; the objective is a pure function of theta. The map
returns values in input order, so serial, joblib and Dask runs give the
same population, generation by generation, bit for bit (tested).

Checkpoint (stop and resume)
----------------------------
After every generation a JSON file is written atomically (temporary file,
then rename; :func:`t2biped.records.safe_files.atomic_write`)::

    {"format": "t2biped-de-checkpoint", "version": 2,
     "settings": {...},              # bounds, budget, popsize, seed, strategy,
                                     # mutation, recombination, init, x0, N_P, G
     "problem": {...},               # every setting that changes the objective
     "problem_hash": "...",          # SHA-256 of "problem" (sorted-key JSON)
     "generation": g, "nfev": n,
     "population": [[...], ...],     # solver's members, scaled to [0, 1]
     "population_theta": [[...]],    # the same in parameter units (for humans)
     "energies": [...],              # objective of each member
     "random_population_index": [...],  # the solver's permutation buffer
     "rng_state": {...},             # bit_generator.state of the generator
     "best_x": [...], "best_fun": f,
     "history": [best_fun after each generation]}

Floats are written with ``repr`` (JSON's float format), which reads back
exactly. Resuming rebuilds the solver with the same settings and the same
``problem`` (the caller's description of its objective, e.g.
:meth:`~t2biped.tuning.objective.Objective.problem`: noise, reading,
estimator, seeds, template, widths, model error, plant, gait, filter Q...;
a mismatch of either raises ParameterError naming the keys that differ,
so a checkpoint copied from another tuning run is never reused), checks
every field (types, shapes, ``0 <= generation <= G``, ``nfev`` of that
generation, finite energies and history, a generator state of the
solver's kind: :func:`load_checkpoint`) and restores the
population, energies, evaluation count, permutation buffer and generator
state: the remaining generations draw exactly the numbers an uninterrupted
run would, so the final result is identical (tested). The solver's
private attributes ``_nfev`` and ``_random_population_index`` are part of
that state; if a scipy release renames them, resuming raises RuntimeError
rather than continuing differently.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

from t2biped.errors import ParameterError
from t2biped.records.safe_files import check_output_path
from t2biped.tuning.checkpoint import (  # noqa: F401
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    _diff_keys,
    _restore,
    _write_checkpoint,
    load_checkpoint,
    problem_hash,
)

# Imports inside functions are lazy on purpose: tqdm and SciPy's private solver load when a run starts.

__all__ = ["optimize", "plan_budget", "OptimizeResult", "Progress", "TqdmProgress", "load_checkpoint",
           "STRATEGIES", "CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "problem_hash"]

#: scipy's built-in mutation strategies.
STRATEGIES: tuple[str, ...] = ("best1bin", "best1exp", "rand1bin", "rand1exp", "rand2bin", "rand2exp",
                               "randtobest1bin", "randtobest1exp", "currenttobest1bin", "currenttobest1exp",
                               "best2bin", "best2exp")


@dataclass(frozen=True)
class Progress:
    """What a progress callback receives after each generation."""

    generation: int
    generations: int
    nfev: int
    nfev_total: int
    best_fun: float
    best_x: np.ndarray


@dataclass
class OptimizeResult:
    """Outcome of :func:`optimize` (after the run, or after ``stop_after``)."""

    x: np.ndarray
    """Best parameter vector found."""
    fun: float
    """Objective at ``x``."""
    nfev: int
    """Objective evaluations so far (all calls, resumed ones included)."""
    generation: int
    """Generations done."""
    generations: int
    """Generations the budget buys (G)."""
    population: np.ndarray
    """Final population, parameter units, shape (N_P, D); row 0 is ``x``."""
    energies: np.ndarray
    """Objective of each member."""
    history: list[float] = field(default_factory=list)
    """Best value after each generation."""
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def done(self) -> bool:
        """The whole budget has been spent."""
        return self.generation >= self.generations


def plan_budget(budget: int, dim: int, popsize: int) -> tuple[int, int, int]:
    """``(N_P, G, nfev)`` for a budget of evaluations (see module docstring)."""
    _check_int(budget, "budget", 1)
    _check_int(dim, "dimension", 1)
    _check_int(popsize, "popsize", 1)
    n_pop = max(5, popsize * dim)
    generations = budget // n_pop - 1
    if generations < 1:
        raise ParameterError(f"budget {budget} is too small: a population of {n_pop} (popsize {popsize} x "
                             f"{dim} parameters) needs at least {2 * n_pop} evaluations for one generation; "
                             f"raise the budget or lower popsize")
    return n_pop, generations, n_pop * (generations + 1)


class TqdmProgress:
    """Progress callback drawing a tqdm bar (stderr): evaluations done, best value."""

    def __init__(self, total: int, initial: int = 0, desc: str = "tuning", disable: bool | None = None) -> None:

        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, desc=desc, unit="eval", file=sys.stderr,
                        disable=disable, dynamic_ncols=True)
        self._last = initial

    def __call__(self, info: Progress) -> None:
        self.bar.update(info.nfev - self._last)
        self._last = info.nfev
        self.bar.set_postfix(gen=f"{info.generation}/{info.generations}", best=f"{info.best_fun:.6g}")

    def close(self) -> None:
        self.bar.close()


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_bounds(bounds: Any) -> np.ndarray:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"bounds must be a sequence of (lower, upper) pairs, got {bounds!r}") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ParameterError(f"bounds must have shape (D, 2) with D >= 1, got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ParameterError("bounds must be finite")
    bad = np.flatnonzero(~(b[:, 0] < b[:, 1]))
    if bad.size:
        raise ParameterError(f"bounds must have lower < upper; entries {bad.tolist()} do not")
    return b


def _check_mutation(mutation: Any) -> float | tuple[float, float]:
    if isinstance(mutation, (tuple, list)):
        if len(mutation) != 2:
            raise ParameterError(f"mutation must be a number or a (min, max) dither pair, got {mutation!r}")
        lo, hi = (float(m) for m in mutation)
        if not 0 <= lo < hi <= 2:
            raise ParameterError(f"mutation dither must satisfy 0 <= min < max <= 2, got {mutation!r}")
        return (lo, hi)
    if isinstance(mutation, bool) or not isinstance(mutation, (int, float)) or not 0 <= mutation <= 2:
        raise ParameterError(f"mutation must lie in [0, 2], got {mutation!r}")
    return float(mutation)


def _settings(bounds: np.ndarray, budget: int, popsize: int, seed: int, strategy: str, mutation: Any,
              recombination: float, init: str, x0: np.ndarray | None, n_pop: int, generations: int) -> dict:
    return {"bounds": bounds.tolist(), "budget": budget, "popsize": popsize, "seed": seed,
            "strategy": strategy, "mutation": list(mutation) if isinstance(mutation, tuple) else mutation,
            "recombination": recombination, "init": init, "x0": None if x0 is None else x0.tolist(),
            "population_size": n_pop, "generations": generations}


def optimize(func: Callable[[np.ndarray], float], bounds: Sequence[Sequence[float]] | np.ndarray,
             budget: int, *, seed: int = 0, popsize: int = 10, strategy: str = "best1bin",
             mutation: float | tuple[float, float] = (0.5, 1.0), recombination: float = 0.7,
             init: str = "latinhypercube", x0: Sequence[float] | np.ndarray | None = None,
             workers: Callable | int = 1, checkpoint: str | Path | None = None, resume: bool = True,
             stop_after: int | None = None,
             progress: bool | Callable[[Progress], None] | None = None,
             problem: dict[str, Any] | None = None) -> OptimizeResult:
    """Minimize ``func`` over the box ``bounds`` by differential evolution.

    Parameters
    ----------
    func:
        ``func(theta) -> float``, theta a 1-D array of length D. Must be
        picklable when ``workers`` runs in other processes.
    bounds:
        (D, 2) lower and upper bounds, finite, lower < upper.
    budget:
        Evaluations N the run may spend; see :func:`plan_budget`.
    seed:
        Seed of the solver's generator (non-negative int).
    popsize, strategy, mutation, recombination, init:
        As in :func:`scipy.optimize.differential_evolution` (``popsize`` is
        the multiplier of D; ``init`` one of 'latinhypercube', 'sobol',
        'halton', 'random').
    x0:
        Optional member placed in the initial population (e.g. the
        calibrated preset's theta), inside the bounds.
    workers:
        1 (serial) or a map callable ``map(func, iterable)`` keeping order
        (:mod:`t2biped.tuning.parallel`).
    checkpoint:
        JSON file written after every generation. With ``resume=True`` and
        an existing file, the run continues from it (same settings
        required); ``resume=False`` starts afresh and overwrites it.
    stop_after:
        Return after this many generations of *this call* (the checkpoint
        allows continuing); None runs to the end of the budget.
    progress:
        True: a tqdm bar (evaluations, best value); a callable receives a
        :class:`Progress` after each generation; None/False: silent.
    problem:
        JSON-able description of what ``func`` computes (every setting that
        changes its values, e.g. ``Objective.problem()``), written into the
        checkpoint; resuming from a checkpoint of another problem raises
        ParameterError naming the keys that differ. None: ``{}``.

    Raises
    ------
    ParameterError
        Any bad argument, naming it; a checkpoint made with other settings.
    PathError
        An unusable checkpoint path (a directory, a missing folder, a FIFO).
    """

    b, budget, seed, popsize, mutation, recombination, x0_arr, stop_after = _check_arguments(
        func, bounds, budget, seed, popsize, strategy, mutation, recombination, init, x0, workers, stop_after)
    n_pop, generations, nfev_total = plan_budget(budget, b.shape[0], popsize)
    settings = _settings(b, budget, popsize, seed, strategy, mutation, recombination, init, x0_arr,
                         n_pop, generations)
    problem = _check_problem(problem)
    ckpt = None
    if checkpoint is not None:

        ckpt = check_output_path(checkpoint, "checkpoint file")

    solver = DifferentialEvolutionSolver(
        func, b, maxiter=generations, popsize=popsize, tol=0.0, atol=0.0, mutation=mutation,
        recombination=recombination, rng=np.random.default_rng(seed), polish=False, init=init,
        updating="deferred", workers=workers, x0=x0_arr, strategy=strategy)
    if solver.num_population_members != n_pop:  # pragma: no cover - scipy changed its rule
        raise RuntimeError(f"scipy's population has {solver.num_population_members} members, expected {n_pop}")
    generation, history = 0, []
    if ckpt is not None and resume and ckpt.exists():
        generation, history = _resume(solver, ckpt, settings, problem, n_pop, generations)
    callback, bar = _progress_callback(progress, nfev_total, int(solver._nfev))
    try:
        save = None if ckpt is None else partial(_write_checkpoint, ckpt, solver, settings, problem)
        generation = _run_generations(solver, generation, generations, stop_after, history, callback,
                                      nfev_total, save)
    finally:
        if bar is not None:
            bar.close()
    return OptimizeResult(x=np.asarray(solver.x).copy(), fun=float(solver.population_energies[0]),
                          nfev=int(solver._nfev), generation=generation, generations=generations,
                          population=solver._scale_parameters(solver.population).copy(),
                          energies=solver.population_energies.copy(), history=history, settings=settings)


def _check_arguments(func, bounds, budget, seed, popsize, strategy, mutation, recombination, init, x0, workers,
                     stop_after) -> tuple:
    """:func:`optimize`'s arguments checked, in the order it documents:
    ``(bounds (D, 2), budget, seed, popsize, mutation, recombination, x0 or None, stop_after)``."""
    if not callable(func):
        raise ParameterError(f"func must be callable, got {type(func).__name__}")
    b = _check_bounds(bounds)
    dim = b.shape[0]
    budget = _check_int(budget, "budget", 1)
    seed = _check_int(seed, "seed", 0)
    popsize = _check_int(popsize, "popsize", 1)
    if strategy not in STRATEGIES:
        raise ParameterError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    mutation = _check_mutation(mutation)
    if isinstance(recombination, bool) or not isinstance(recombination, (int, float)) \
            or not 0 <= recombination <= 1:
        raise ParameterError(f"recombination must lie in [0, 1], got {recombination!r}")
    recombination = float(recombination)
    if init not in ("latinhypercube", "sobol", "halton", "random"):
        raise ParameterError(f"init must be 'latinhypercube', 'sobol', 'halton' or 'random', got {init!r}")
    if init == "sobol":
        raise ParameterError("init='sobol' rounds the population up to a power of two, which breaks the "
                             "fixed budget; use 'latinhypercube', 'halton' or 'random'")
    x0_arr = None
    if x0 is not None:
        x0_arr = np.asarray(x0, dtype=float)
        if x0_arr.shape != (dim,):
            raise ParameterError(f"x0 must have shape ({dim},), got {x0_arr.shape}")
        out = np.flatnonzero((x0_arr < b[:, 0]) | (x0_arr > b[:, 1]) | ~np.isfinite(x0_arr))
        if out.size:
            raise ParameterError(f"x0 lies outside the bounds at entries {out.tolist()}")
    if not (workers == 1 or callable(workers)) or isinstance(workers, bool):
        raise ParameterError(f"workers must be 1 or a map callable map(func, iterable), got {workers!r}")
    if stop_after is not None:
        stop_after = _check_int(stop_after, "stop_after", 1)
    return b, budget, seed, popsize, mutation, recombination, x0_arr, stop_after


def _check_problem(problem: dict[str, Any] | None) -> dict[str, Any]:
    """The objective's description as it reads back from the checkpoint's JSON (None: ``{}``)."""
    if problem is None:
        problem = {}
    if not isinstance(problem, dict):
        raise ParameterError(f"problem must be a dict of the objective's settings, got {type(problem).__name__}")
    return json.loads(json.dumps(problem, sort_keys=True, default=repr))


def _resume(solver: Any, ckpt: Path, settings: dict, problem: dict, n_pop: int,
            generations: int) -> tuple[int, list[float]]:
    """Restore ``solver`` from the checkpoint ``ckpt`` after checking it belongs to this run:
    ``(generation, history)`` to continue from."""
    data = load_checkpoint(ckpt)
    diff = _diff_keys(settings, data["settings"])
    if diff:
        raise ParameterError(f"{ckpt}: checkpoint was made with other settings ({', '.join(diff)}); "
                             f"use the same ones, or start afresh (--fresh, resume=False)")
    if data["problem_hash"] != problem_hash(problem):
        diff = _diff_keys(problem, data["problem"])
        raise ParameterError(f"{ckpt}: checkpoint belongs to another tuning problem (differs in "
                             f"{', '.join(diff)}); use the same settings, another --out, or start "
                             "afresh (--fresh, resume=False)")
    if data["generation"] > generations:
        raise ParameterError(f"{ckpt}: checkpoint field 'generation' is {data['generation']}, past the "
                             f"budget's {generations} generations")
    expected = n_pop * (data["generation"] + 1) if data["generation"] else 0
    if data["nfev"] != expected:
        raise ParameterError(f"{ckpt}: checkpoint field 'nfev' is {data['nfev']}, but generation "
                             f"{data['generation']} of {n_pop} members has spent {expected}")
    _restore(solver, data, ckpt)
    return int(data["generation"]), [float(v) for v in data["history"]]


def _progress_callback(progress: Any, nfev_total: int,
                       initial: int) -> tuple[Callable[[Progress], None] | None, TqdmProgress | None]:
    """``(callback, bar)`` for :func:`optimize`'s ``progress``; ``bar`` (to close) when it is True."""
    if progress is True:
        bar = TqdmProgress(nfev_total, initial=initial, disable=False)
        return bar, bar
    if progress in (None, False):
        return None, None
    if callable(progress):
        return progress, None
    raise ParameterError(f"progress must be True, False, None or a callable, got {progress!r}")


def _run_generations(solver: Any, generation: int, generations: int, stop_after: int | None,
                     history: list[float], callback: Callable[[Progress], None] | None, nfev_total: int,
                     save: Callable[[int, list[float]], None] | None) -> int:
    """Step ``solver`` one generation at a time up to ``generations`` (or ``stop_after`` of them), appending
    the best value to ``history`` and calling ``save(generation, history)`` (the checkpoint) then
    ``callback`` after each; the generation reached."""
    done_here = 0
    with solver:
        while generation < generations and (stop_after is None or done_here < stop_after):
            next(solver)
            generation += 1
            done_here += 1
            history.append(float(solver.population_energies[0]))
            if save is not None:
                save(generation, history)
            if callback is not None:
                callback(Progress(generation, generations, int(solver._nfev), nfev_total,
                                  float(solver.population_energies[0]), np.asarray(solver.x).copy()))
    return generation
