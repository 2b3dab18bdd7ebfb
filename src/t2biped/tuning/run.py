"""One tuning run end to end: objective, optimizer, preset file, held-out report.

:func:`tune` is what ``t2biped tune`` calls: it builds the closed-loop
:class:`~t2biped.tuning.objective.Objective` on the training seeds,
minimizes it by differential evolution with the checkpoint beside the
output (``PRESET.toml.ckpt.json``, so an interrupted run resumes), writes
the preset with its provenance, and evaluates the tuned controller, and
the template it started from, on **held-out** seeds (never the training
ones; by default 1000 .. 1000 + n - 1).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..control.trunk import FrameMap, TrunkCompensator
from ..errors import ParameterError
from ..experiments.stats import mean_ci, rate_ci
from ..records.safe_files import check_output_path
from ..sim import SimConfig, simulate_many
from .objective import Objective, controller_for, run_outcomes
from .optimizer import optimize
from .parallel import population_map
from .params import ParamSpace
from .provenance import provenance_record, write_tuned_preset

__all__ = ["TuneResult", "tune", "held_out", "held_out_named", "HOLDOUT_FIRST_SEED"]

#: First held-out seed: far from the training seeds 0 .. N-1.
HOLDOUT_FIRST_SEED = 1000


@dataclass
class TuneResult:
    path: Path
    kind: str
    train_seeds: list[int]
    holdout_seeds: list[int]
    score: float
    nfev: int
    train: tuple[float, float]
    """(tip rate, mean MZSM) on the training seeds."""
    holdout: dict[str, Any]
    """Held-out statistics of the tuned preset and of the template."""


def _stats(results: Sequence[Any], half_sole: float) -> dict[str, Any]:
    """Tip rate (Wilson 95%) and mean MZSM (95% t-interval) of ``simulate_many`` results."""

    failed, mzsm = run_outcomes(results, half_sole)
    tip, m = rate_ci(int(failed.sum()), len(results)), mean_ci(mzsm)
    return {"tip_rate": tip.rate, "tip_ci": (tip.low, tip.high), "mzsm": m.mean, "mzsm_ci": (m.low, m.high),
            "n": len(results)}


def held_out(preset: Any, kind: str, sim_config: Any, seeds: Sequence[int]) -> dict[str, Any]:
    """Held-out statistics of an in-memory preset written in our frames (a tuned one)."""


    config = dataclasses.replace(sim_config, controller=f"{kind}flc")
    flc = TrunkCompensator(controller_for(preset, kind), FrameMap())
    return _stats(simulate_many(config, list(seeds), compensator=flc, errors="return"),
                  config.biped.sole_length / 2)


def held_out_named(preset: str, kind: str, sim_config: Any, seeds: Sequence[int]) -> dict[str, Any]:
    """Held-out statistics of a built-in preset through the loop's own controller,
    with the preset's own frame map (the ``paper`` preset's documented shift)."""


    config = dataclasses.replace(sim_config, controller=f"{kind}flc", preset=preset)
    return _stats(simulate_many(config, list(seeds), errors="return"), config.biped.sole_length / 2)


def tune(out: str | Path, *, kind: str = "t2", sim_config: Any = None, train_seeds: Sequence[int] = range(4),
         holdout_seeds: Sequence[int] | None = None, budget: int = 240, popsize: int = 2, seed: int = 0,
         template: str = "calibrated", widths: str = "shared", input_centres: bool = False,
         model_error: float = 0.0, backend: Any = None, resume: bool = True, progress: bool | None = None
         ) -> TuneResult:
    """Tune a T1FLC or T2FLC (``kind``), write ``out`` (a .toml preset), report held out."""



    out = Path(out)
    if out.suffix != ".toml":
        raise ParameterError(f"the tuned preset must be a .toml file, got {str(out)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    check_output_path(out, "tuned preset")
    sim_config = SimConfig(controller=f"{kind}flc", preset=template) if sim_config is None else sim_config
    train = [int(s) for s in train_seeds]
    if holdout_seeds is None:
        holdout_seeds = range(HOLDOUT_FIRST_SEED, HOLDOUT_FIRST_SEED + 50)
    hold = [int(s) for s in holdout_seeds]
    if set(train) & set(hold):
        raise ParameterError("held-out seeds must not include training seeds: "
                             f"{sorted(set(train) & set(hold))[:5]}")
    space = ParamSpace(template, kind=kind, widths=widths, input_centres=input_centres)
    objective = Objective(sim_config, train, kind=kind, space=space, model_error=model_error)
    with population_map(backend) as workers:
        result = optimize(objective, objective.bounds, budget, seed=seed, popsize=popsize,
                          x0=space.encode(template), workers=workers,
                          checkpoint=out.with_name(out.name + ".ckpt.json"), resume=resume,
                          progress=progress if progress is not None else None,
                          problem={**objective.problem(), "holdout_seeds": hold,
                                   "plant_model_error": model_error})
    train_stats = objective.evaluate(np.asarray(result.x))
    path = write_tuned_preset(out, objective, result, name=out.stem,
                              description=f"{kind.upper()}FLC tuned by t2biped tune on seeds {train[0]}-{train[-1]}",
                              provenance=provenance_record(objective, result, train=train_stats))
    config = dataclasses.replace(sim_config, model_error=model_error)
    holdout = {"tuned": held_out(space.decode(np.asarray(result.x)), kind, config, hold),
               "template": held_out_named(template, kind, config, hold)}
    return TuneResult(path=path, kind=kind, train_seeds=train, holdout_seeds=hold, score=float(result.fun),
                      nfev=int(getattr(result, "nfev", budget)), train=train_stats, holdout=holdout)
