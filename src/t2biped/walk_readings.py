"""What a :class:`~t2biped.sim.SimConfig` sets on the preview walk beyond its gait, plant, noise and
estimator: the plant's robot under model error, the ``torque`` reading, the filters' fixed Q.

Readings of the process noise w on the walk (``SimConfig.process_noise_on``):

* ``model``: w only in the filters' Q (the plant is deterministic);
* ``torque``: a random joint torque w ~ N(0, VAR I_6) added to the applied torque over every
  25 ms hold, on both plants, drawn from the run's generator after that sample's measurement
  (so a ``model`` run draws exactly what it drew before); VAR is ``process_noise_torque``, else
  ``process_noise`` read as (N m)^2.

``state`` (w added to the true state) is not offered on the walk: a contact plant's state cannot be
moved without breaking its contacts.
"""

from __future__ import annotations

from typing import Any

__all__ = ["WALK_READINGS", "plant_robot", "walk_torque_variance", "walk_run_options"]

#: Readings of w the preview walk takes (``SimConfig.process_noise_on``).
WALK_READINGS = ("model", "torque")


def plant_robot(params, model_error: float = 0.0, payload: float = 0.0, seed: int = 0):
    """The robot the walk's plant is built from: ``params`` itself (nominal, bit for bit) when
    ``model_error`` = ``payload`` = 0, else the perturbed robot of
    :func:`t2biped.uncertainty.plant_params_for_seed` for ``seed`` (masses, inertias, CoMs scaled by
    factors in [1 - E, 1 + E]); the plan, controller and filters keep ``params``."""
    if not model_error and not payload:
        return params
    from .uncertainty import plant_params_for_seed
    return plant_params_for_seed(params, float(model_error), float(payload), int(seed))


def walk_torque_variance(config) -> float | None:
    """The ``torque`` reading's variance on the walk ((N m)^2 per joint, per hold), or None (other
    readings): ``process_noise_torque`` if given, else ``process_noise`` read as a torque variance
    (w ~ N(0, VAR I_6) added to the applied torque; the paper's 1e-3 is 0.03 N m std)."""
    if config.process_noise_on != "torque":
        return None
    v = config.process_noise if config.process_noise_torque is None else config.process_noise_torque
    return float(v) if v else None


def walk_run_options(config) -> dict[str, Any]:
    """The keywords of :func:`t2biped.preview_walk.walk_preview` a :class:`~t2biped.sim.SimConfig`
    sets beyond the gait, plant, robot, noise and estimator: ``sensing`` (``walk_sensing``, with
    ``filter_q`` = ``filter_process_noise`` when that is given: Q = VAR I_14), ``torque_noise``
    (:func:`walk_torque_variance`), ``model_error`` and ``payload``."""
    from dataclasses import replace

    sensing = config.walk_sensing
    if config.filter_process_noise is not None:
        sensing = replace(sensing, filter_q=float(config.filter_process_noise))
    return {"sensing": sensing, "torque_noise": walk_torque_variance(config),
            "model_error": float(config.model_error), "payload": float(config.payload)}
