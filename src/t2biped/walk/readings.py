"""What a :class:`~t2biped.sim.SimConfig` sets on the preview walk beyond its gait, plant, noise and
estimator: the plant's robot under model error, the ``torque`` reading, the filters' fixed Q.

Readings of the process noise w on the walk (``SimConfig.process_noise_on``):

* ``model``: w only in the filters' Q (the plant is deterministic);
* ``torque``: a random joint torque w ~ N(0, diag(VAR)) added to the applied torque over every
  25 ms hold, on both plants, drawn from the run's generator after that sample's measurement
  (so a ``model`` run draws exactly what it drew before); VAR is ``process_noise_torque`` on every
  joint, else per joint the paper loop's scale (:func:`walk_torque_variance`).

``state`` (w added to the true state) is not offered on the walk: a contact plant's state cannot be
moved without breaking its contacts.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.whole_body import walker_model
from ..gaits.preview import plan_preview_walk
from ..loop.registry import gait_kind
from ..robot.uncertainty import plant_params_for_seed

__all__ = ["WALK_READINGS", "plant_robot", "walk_torque_variance", "walk_run_options"]

#: Readings of w the preview walk takes (``SimConfig.process_noise_on``).
WALK_READINGS = gait_kind("preview").readings


def plant_robot(params, model_error: float = 0.0, payload: float = 0.0, seed: int = 0):
    """The robot the walk's plant is built from: ``params`` itself (nominal, bit for bit) when
    ``model_error`` = ``payload`` = 0, else the perturbed robot of
    :func:`t2biped.robot.uncertainty.plant_params_for_seed` for ``seed`` (masses, inertias, CoMs scaled by
    factors in [1 - E, 1 + E]); the plan, controller and filters keep ``params``."""
    if not model_error and not payload:
        return params
    return plant_params_for_seed(params, float(model_error), float(payload), int(seed))


def walk_torque_variance(config):
    """The ``torque`` reading's variance on the walk ((N m)^2, per joint and hold: (6,)), or None (other
    readings, or no noise). ``process_noise_torque`` if given (every joint); else the paper loop's
    scale (:func:`t2biped.loop.build.torque_noise`): sigma_j = sqrt(q_r) M_jj(q0) / T, q_r the rate
    variance (``rate_noise``, paper 1e-3), M_jj the walker's joint inertia at the plan's initial
    state: over one hold its direct effect on joint j's rate, the others locked, is the paper's
    0.032 rad/s. (One variance for all joints would be meaningless here: the foot's inertia is
    hundreds of times the trunk-side joints' smaller, so 1e-3 (N m)^2 tips the robot at once.)"""
    if config.process_noise_on != "torque":
        return None
    if config.process_noise_torque is not None:
        return np.full(6, float(config.process_noise_torque)) if config.process_noise_torque else None
    if not config.rate_noise:
        return None


    g = config.preview.replace(steps=1)
    plan = plan_preview_walk(g, config.biped)
    m = walker_model(config.biped)
    M = pin.crba(m, m.createData(), np.concatenate([plan.base[0], plan.q[0]]))
    sigma = math.sqrt(config.rate_noise) * np.diag(M)[3:9] / g.sample_time
    return sigma ** 2


def walk_run_options(config) -> dict[str, Any]:
    """The keywords of :func:`t2biped.walk.loop.walk_preview` a :class:`~t2biped.sim.SimConfig`
    sets beyond the gait, plant, robot, noise and estimator: ``sensing`` (``walk_sensing``, with
    ``filter_q`` = ``filter_process_noise`` when that is given: Q = VAR I_14), ``torque_noise``
    (:func:`walk_torque_variance`), ``model_error`` and ``payload``."""

    sensing = config.walk_sensing
    if config.filter_process_noise is not None:
        sensing = replace(sensing, filter_q=float(config.filter_process_noise))
    return {"sensing": sensing, "torque_noise": walk_torque_variance(config),
            "model_error": float(config.model_error), "payload": float(config.payload)}
