r"""The tuning objective on the preview walk: steps walked first, then falls, then MZSM.

:class:`WalkObjective` is :class:`~t2biped.tuning.objective.Objective` with
the closed loop replaced by walks of the preview gait
(``SimConfig(gait_name="preview", controller="t1flc"/"t2flc", ...)``,
:func:`t2biped.sim.simulate`): the candidate preset theta decodes to is
written to a temporary ``.toml`` (a preset file is in our frames, the way a
tuned preset is read everywhere else) and every training seed walks once
with it.

Per run r of n, with S the planned steps and h = sole_length / 2:
s_r in {0..S} the steps walked, f_r = 1 if the walk fell, m_r its MZSM over
the walk (m); a run that raised a :class:`~t2biped.errors.SimulationError`
counts s_r = 0, f_r = 1, m_r = -h. With A = nS - sum_r s_r (steps missed),
F = sum_r f_r (falls) and u = (h - clip(mean_r m_r, -h, h)) / (2h) in [0, 1]:

.. math::

    J = \frac{1}{nS}\left(A + \frac{F + u/2}{n + 1}\right)

Why it is lexicographic in (steps walked, -falls, MZSM): A and F are
integers. F + u/2 <= n + 1/2 < n + 1, so the second term is < 1 and one
more step walked (A smaller by 1) always wins, whatever the falls and
margins; among equal A, u/2 <= 1/2 < 1, so one fall fewer always wins;
among equal A and F, J decreases strictly with the mean MZSM (inside
[-h, h]; a margin never exceeds h). A fall is counted apart from the steps
because a walk can fall after its last counted step (in the final double
support) and still walk S steps.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from t2biped.errors import ParameterError, ReachError, SimulationError
from t2biped.experiments.stats import mean_ci, rate_ci
from t2biped.fuzzy.preset import write_preset
from t2biped.loop.registry import GAIT_KINDS, gait_kind
from t2biped.records.safe_files import check_output_path
from t2biped.sim import simulate
from t2biped.tuning.objective import Objective, _config_for

from .optimizer import optimize
from .parallel import population_map
from .params import ParamSpace
from .provenance import provenance_record, write_tuned_preset

__all__ = ["WalkObjective", "walk_score", "walk_outcomes", "walk_stats"]


def walk_score(steps_walked: Sequence[int], fell: Sequence[bool], mean_mzsm: float, steps: int,
               half_sole: float = 0.05) -> float:
    """J of the module docstring from the runs' steps walked, falls and mean MZSM (m)."""
    s = np.asarray(steps_walked, dtype=float)
    f = np.asarray(fell, dtype=bool)
    n = s.size
    if n < 1 or f.size != n:
        raise ParameterError(f"need one steps-walked and one fell per run (at least one run), got {s.size}, {f.size}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ParameterError(f"steps must be an integer >= 1, got {steps!r}")
    if np.any(s < 0) or np.any(s > steps) or np.any(s != np.round(s)):
        raise ParameterError(f"steps walked must be integers in [0, {steps}], got {s.tolist()}")
    if not (math.isfinite(half_sole) and half_sole > 0):
        raise ParameterError(f"half_sole must be a finite length > 0 (m), got {half_sole!r}")
    if math.isnan(mean_mzsm):
        raise ParameterError("mean_mzsm is NaN")
    h = float(half_sole)
    u = (h - min(max(float(mean_mzsm), -h), h)) / (2.0 * h)
    missed = n * steps - float(s.sum())
    return float((missed + (float(f.sum()) + u / 2.0) / (n + 1)) / (n * steps))


def walk_outcomes(config: Any, seeds: Sequence[int], preset: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per seed (steps walked, fell, MZSM over the walk) of ``config`` on the preview gait.

    ``preset``: an in-memory :class:`~t2biped.fuzzy.FuzzyPreset` (written to
    a temporary .toml for the walk), or None for ``config.preset`` as it is.
    A run that raises :class:`~t2biped.errors.SimulationError`, or a candidate whose trunk lean cannot
    be planned (:class:`~t2biped.errors.ReachError`: the hip out of the legs' reach), walked 0 steps,
    fell, and has MZSM -sole_length/2: an infeasible point of the search, not an error of the user's."""

    half = 0.5 * config.biped.sole_length
    steps, fell, mzsm = (np.empty(len(seeds), dtype=int), np.empty(len(seeds), dtype=bool),
                         np.empty(len(seeds)))
    with tempfile.TemporaryDirectory(prefix="t2biped-walk-tune-") as tmp:
        if preset is not None:
            config = dataclasses.replace(config, preset=str(write_preset(preset, Path(tmp) / "candidate.toml")))
        for i, seed in enumerate(seeds):
            try:
                walk = simulate(config, int(seed)).meta["walk"]
            except (SimulationError, ReachError):
                steps[i], fell[i], mzsm[i] = 0, True, -half
                continue
            m = walk.get("mzsm")
            steps[i], fell[i] = int(walk["steps_walked"]), bool(walk["fell"])
            mzsm[i] = -half if m is None or not math.isfinite(m) else float(m)
    return steps, fell, mzsm


def walk_stats(steps: Sequence[int], fell: Sequence[bool], mzsm: Sequence[float], planned: int) -> dict[str, Any]:
    """Steps walked (mean, 95 % t-interval), walked all and fell (rates, Wilson 95 %), MZSM (mean, 95 % t)."""

    s, m = mean_ci(steps), mean_ci(mzsm)
    done = rate_ci(int(sum(int(x) >= planned for x in steps)), len(steps))
    falls = rate_ci(int(sum(bool(x) for x in fell)), len(steps))
    return {"n": len(steps), "steps_walked": s.mean, "steps_ci": (s.low, s.high),
            "walked_all": done.rate, "walked_all_ci": (done.low, done.high),
            "fall_rate": falls.rate, "fall_ci": (falls.low, falls.high),
            "mzsm": m.mean, "mzsm_ci": (m.low, m.high)}


@dataclass(frozen=True)
class WalkObjective(Objective):
    """``J(theta)`` on the preview walk (module docstring); fields as for
    :class:`~t2biped.tuning.objective.Objective`, ``sim_config`` with
    ``gait_name="preview"`` (its ``gait.steps`` the walk's length)."""

    def __post_init__(self) -> None:
        gait = getattr(self.sim_config, "gait_name", None)
        if gait not in GAIT_KINDS or not gait_kind(gait).walk_loop:
            raise ParameterError(f"WalkObjective needs a SimConfig of a walking gait (gait_name='preview'), "
                                 f"got gait_name {gait!r}")
        super().__post_init__()

    @property
    def steps(self) -> int:
        return int(self.sim_config.gait.steps)

    def config(self) -> Any:
        """The loop's configuration with this objective's controller type and model error."""

        return _config_for(self.sim_config, self.kind, self.model_error, self.payload)

    def outcomes(self, theta: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per training seed (steps walked, fell, MZSM) of theta's preset."""
        return walk_outcomes(self.config(), self.seeds, self.space.decode(theta))

    def evaluate(self, theta: Sequence[float] | np.ndarray) -> tuple[float, float]:
        """``(fall_rate, mean_mzsm)`` of theta (the pair a tuning provenance records)."""
        _, fell, mzsm = self.outcomes(theta)
        return float(np.mean(fell)), float(np.mean(mzsm))

    def __call__(self, theta: Sequence[float] | np.ndarray) -> float:
        steps, fell, mzsm = self.outcomes(theta)
        return walk_score(steps, fell, float(np.mean(mzsm)), self.steps, 0.5 * self.sim_config.biped.sole_length)

    def describe(self) -> str:
        return (f"J = (A + (F + u/2) / (n + 1)) / (n S): A steps missed, F falls, u = (h - clip(mean_mzsm, -h, h)) "
                f"/ 2h, h = sole/2, n = {len(self.seeds)} walks of S = {self.steps} steps; "
                f"{self.kind.upper()}FLC on the preview walk (t2biped.tuning.walk_objective)")


def tune_walk(out: str | Path, *, kind: str, sim_config: Any, train_seeds: Sequence[int], budget: int,
              popsize: int = 2, seed: int = 0, template: str = "calibrated", model_error: float = 0.0,
              backend: Any = None, resume: bool = True, progress: bool | None = None,
              holdout_seeds: Sequence[int] = ()) -> dict[str, Any]:
    """Tune a T1FLC or T2FLC (``kind``) on the preview walk by differential evolution and write ``out``.

    The same optimizer, checkpoint (``out.ckpt.json``: an interrupted run
    resumes) and provenance as :func:`t2biped.tuning.run.tune`, with
    :class:`WalkObjective`. Returns the preset's path and the training
    statistics (:func:`walk_stats`) of the tuned preset."""


    out = Path(out)
    if out.suffix != ".toml":
        raise ParameterError(f"the tuned preset must be a .toml file, got {str(out)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    check_output_path(out, "tuned preset")
    train = [int(s) for s in train_seeds]
    if set(train) & {int(s) for s in holdout_seeds}:
        raise ParameterError("held-out seeds must not include training seeds")
    space = ParamSpace(template, kind=kind)
    objective = WalkObjective(sim_config, train, kind=kind, space=space, model_error=model_error)
    with population_map(backend) as workers:
        result = optimize(objective, objective.bounds, budget, seed=seed, popsize=popsize,
                          x0=space.encode(template), workers=workers,
                          checkpoint=out.with_name(out.name + ".ckpt.json"), resume=resume, progress=progress,
                          problem={**objective.problem(), "holdout_seeds": [int(s) for s in holdout_seeds],
                                   "plant_model_error": model_error, "objective": "walk"})
    steps, fell, mzsm = objective.outcomes(np.asarray(result.x))
    stats = walk_stats(steps, fell, mzsm, objective.steps)
    record = provenance_record(objective, result, train=(float(np.mean(fell)), float(np.mean(mzsm))))
    # on the walk the provenance's "tip rate" is the fall rate; the steps walked are the first criterion
    record.update({"train_fall_rate": stats["fall_rate"], "train_mean_steps_walked": stats["steps_walked"],
                   "walk_steps": objective.steps})
    path = write_tuned_preset(out, objective, result, name=out.stem,
                              description=f"{kind.upper()}FLC tuned on the preview walk by t2biped compare-types "
                                          f"on seeds {train[0]}-{train[-1]}", provenance=record)
    return {"path": path, "train": stats, "score": float(result.fun), "nfev": int(getattr(result, "nfev", budget))}
