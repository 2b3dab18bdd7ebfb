"""Write a tuned preset with a record of how it was made.

The file is an ordinary preset (:mod:`t2biped.fuzzy.preset`; loadable with
``T2FLC.from_preset(path)`` / ``T1FLC.from_preset(path)``) with a
``[provenance]`` table:

==================  =====================================================
key                 content
==================  =====================================================
objective           the scalar minimized (:meth:`Objective.describe`)
controller          ``t2flc`` or ``t1flc``
estimator, plant    the training loop's (SimConfig)
noise_reading       ``SimConfig.process_noise_on`` (model / state / torque)
process_noise ...   ``process_noise``, ``measurement_noise`` (variances),
                    ``filter_process_noise`` (-1 = the default Q)
model_error         relative half-width of the plant perturbation (0: none)
payload             kg on the trunk (0: none)
training_seeds      the seeds of the training runs
budget, nfev        evaluations allowed / spent; generations, population
optimizer           the algorithm and its settings, ``optimizer_seed``
scipy_version       the DE engine's version
best_score          J of the result; ``train_tip_rate``, ``train_mean_mzsm``
theta_names, theta  the tuned vector and its layout (ParamSpace)
template            the template preset's name
project             ``t2biped <version>``
==================  =====================================================

Nothing depends on the date, the host or the path: the same seed and
settings give the same file byte for byte (tested).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import scipy

import t2biped
from t2biped.errors import ParameterError
from t2biped.fuzzy.preset import FuzzyPreset, write_preset
from t2biped.tuning.objective import Objective
from t2biped.tuning.optimizer import OptimizeResult

__all__ = ["provenance_record", "tuned_preset", "write_tuned_preset"]

HEADER = ("Tuned by t2biped.tuning (differential evolution on the closed loop); see [provenance].\n"
          "Regenerate with the same settings and seed to get this file byte for byte.")


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    return v


def provenance_record(objective: Objective, result: OptimizeResult,
                      train: tuple[float, float] | None = None) -> dict[str, Any]:
    """The ``[provenance]`` table of a tuning run (see the module table).

    ``train``: ``objective.evaluate(result.x)`` if already known (else it is
    computed: one more evaluation).
    """


    if not isinstance(objective, Objective):
        raise ParameterError(f"objective must be a t2biped.tuning.objective.Objective, "
                             f"got {type(objective).__name__}")
    if not isinstance(result, OptimizeResult):
        raise ParameterError(f"result must be an OptimizeResult, got {type(result).__name__}")
    cfg = objective.sim_config
    tip, mzsm = objective.evaluate(result.x) if train is None else train
    s = result.settings
    mutation = s.get("mutation")
    return _plain({
        "objective": objective.describe(),
        "controller": f"{objective.kind}flc",
        "estimator": cfg.estimator,
        "plant": cfg.plant,
        "noise_reading": cfg.process_noise_on,
        "process_noise": cfg.process_noise,
        "measurement_noise": cfg.measurement_noise,
        "filter_process_noise": -1.0 if cfg.filter_process_noise is None else cfg.filter_process_noise,
        "model_error": 0.0 if objective.model_error is None else objective.model_error,
        "payload": 0.0 if objective.payload is None else objective.payload,
        "training_seeds": list(objective.seeds),
        "budget": s.get("budget"),
        "nfev": result.nfev,
        "generations": result.generation,
        "population_size": s.get("population_size"),
        "optimizer": (f"differential evolution, scipy DifferentialEvolutionSolver, strategy {s.get('strategy')}, "
                      f"mutation {mutation}, recombination {s.get('recombination')}, init {s.get('init')}, "
                      f"updating deferred, no polish"),
        "optimizer_seed": s.get("seed"),
        "scipy_version": scipy.__version__,
        "best_score": result.fun,
        "train_tip_rate": tip,
        "train_mean_mzsm": mzsm,
        "template": objective.space.template.name,
        "theta_layout": f"widths={objective.space.widths}, input_centres={objective.space.input_centres}, "
                        f"monotone={objective.space.monotone}",
        "theta_names": objective.space.names,
        "theta": result.x,
        "project": f"t2biped {t2biped.__version__}",
    })


def tuned_preset(objective: Objective, result: OptimizeResult, name: str = "tuned",
                 description: str | None = None, provenance: Mapping[str, Any] | None = None) -> FuzzyPreset:
    """The preset of ``result.x`` with its provenance record attached."""
    record = provenance_record(objective, result) if provenance is None else dict(provenance)
    p = objective.space.decode(result.x, name=name, description=(
        description if description is not None else
        f"{objective.kind.upper()}FLC tuned by differential evolution on the closed loop (t2biped.tuning)"))
    return FuzzyPreset(name=p.name, description=p.description, hip=p.hip, ankle=p.ankle, trunk=p.trunk,
                       rules=p.rules, frames=dict(p.frames), provenance=record)


def write_tuned_preset(path: str | os.PathLike[str], objective: Objective, result: OptimizeResult,
                       name: str = "tuned", description: str | None = None,
                       provenance: Mapping[str, Any] | None = None) -> Path:
    """Write the tuned preset as TOML at ``path`` (atomically); return the path."""
    return write_preset(tuned_preset(objective, result, name, description, provenance), path, header=HEADER)
