"""The one table of names: every plant, estimator and controller the loop knows, with what it can do.

Light on purpose (no Pinocchio, no MuJoCo at import): the command line builds
its choices from it. A name is compared here and nowhere else; what a kind
can do ("a tip is a fall", "supports model error", "runs batched") is a
property of its entry, read by the loop, the metrics and the reports. A new
plant, estimator or controller is one file plus one line here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError

__all__ = ["PlantKind", "EstimatorKind", "ControllerKind", "GaitKind", "PLANT_KINDS", "ESTIMATOR_KINDS",
           "CONTROLLER_KINDS", "GAIT_KINDS", "plant_kind", "estimator_kind", "controller_kind", "gait_kind",
           "resolve"]


def resolve(path: str) -> Any:
    """The object a ``"package.module:name"`` path names, imported on first use."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class PlantKind:
    """A true-dynamics plant (:class:`t2biped.plants.Plant`)."""

    name: str
    factory: str
    """``module:class`` of the plant."""
    tip_is_fall: bool
    """The foot is held flat by the model (welded), so a true ZMP off the sole is
    a tip and counts as a fall; False on a contact plant, where the CoP cannot
    leave the sole and a tip is measured (the foot turns)."""
    model_error: bool
    """Can draw a perturbed robot per run (``SimConfig.model_error``, ``payload``) on the paper's step."""
    text: str
    """How the reports name it."""
    walk_model_error: bool = True
    """The preview walk's plant of this kind is built from the run's perturbed robot
    (:func:`t2biped.walk_readings.plant_robot`; MuJoCo's MJCF from it, :mod:`t2biped.robot.mjcf`)."""


@dataclass(frozen=True)
class EstimatorKind:
    name: str
    filters: bool
    """An estimator at all (``none``: the loop reads the measurement)."""
    random: bool
    """Draws random numbers of its own (the particle filters): a run is then not
    deterministic even without noise."""
    batched: bool
    """One filter for the whole batch (:mod:`t2biped.estimation.batch`, batch-size
    invariant) rather than one per run (the particle filters draw from per-run
    generators)."""
    text: str
    walk: bool = True
    """Runs on the preview walk (:mod:`t2biped.walk_sensing`, on its 14 channels)."""
    paper_step: bool = True
    """Runs on the paper's step (the stage loop, :mod:`t2biped.estimation`)."""


@dataclass(frozen=True)
class ControllerKind:
    name: str
    fuzzy: bool
    """Fuzzy trunk compensation (T1FLC/T2FLC), with a preset."""
    joint: str
    """Joint controller: ``"ctc"`` (computed torque, eq. 33) or ``"pid"``."""
    text: str


@dataclass(frozen=True)
class GaitKind:
    name: str
    runner: str | None
    """``module:function`` ``(config, seed) -> RunRecord`` that runs this gait's walk by
    itself, or None for the stage loop (:mod:`t2biped.loop.lockstep`)."""
    text: str


GAIT_KINDS: dict[str, GaitKind] = {
    "paper": GaitKind("paper", runner=None, text="the paper's single-support step (repeated with --steps)"),
    "preview": GaitKind("preview", runner="t2biped.preview_walk:preview_record",
                        text="ZMP preview control with double support (Kajita 2003)"),
}

PLANT_KINDS: dict[str, PlantKind] = {
    "rigid": PlantKind("rigid", "t2biped.plants.rigid:RigidPlant", tip_is_fall=True, model_error=True,
                       text="the welded-foot plant (the paper's: the stance foot cannot tip or slide)"),
    "mujoco": PlantKind("mujoco", "t2biped.plants.mujoco:MujocoPlant", tip_is_fall=False, model_error=False,
                        text="the MuJoCo contact plant (both feet on a floor; the ZMP is the measured centre "
                             "of pressure)"),
}
ESTIMATOR_KINDS: dict[str, EstimatorKind] = {
    "none": EstimatorKind("none", filters=False, random=False, batched=False,
                          text="no estimator (the raw measurement)"),
    "srukf": EstimatorKind("srukf", filters=True, random=False, batched=True, text="SRUKF predictions"),
    "ukf": EstimatorKind("ukf", filters=True, random=False, batched=True, text="UKF predictions"),
    "ekf": EstimatorKind("ekf", filters=True, random=False, batched=True, text="EKF predictions"),
    # on the preview walk 'pf' draws from the optimal proposal (t2biped.walk_sensing.WalkFilter)
    "pf": EstimatorKind("pf", filters=True, random=True, batched=False, text="particle-filter predictions"),
    "pf-optimal": EstimatorKind("pf-optimal", filters=True, random=True, batched=False,
                                text="optimal-proposal particle-filter predictions", walk=False),
    # the preview walk's own (t2biped.walk_sensing; refused on the paper's step)
    "joint-kf": EstimatorKind("joint-kf", filters=True, random=False, batched=False,
                              text="per-joint Kalman filter driven by the commanded acceleration",
                              paper_step=False),
}
CONTROLLER_KINDS: dict[str, ControllerKind] = {
    "pid": ControllerKind("pid", fuzzy=False, joint="pid", text="the PID baseline"),
    "ctc": ControllerKind("ctc", fuzzy=False, joint="ctc", text="computed torque alone (no trunk control)"),
    "t1flc": ControllerKind("t1flc", fuzzy=True, joint="ctc", text="type-1 fuzzy trunk control"),
    "t2flc": ControllerKind("t2flc", fuzzy=True, joint="ctc", text="type-2 fuzzy trunk control"),
}


def _lookup(table: dict[str, Any], name: str, what: str) -> Any:
    try:
        return table[name]
    except (KeyError, TypeError):
        raise ParameterError(f"unknown {what} {name!r}; choose from {', '.join(table)}") from None


def plant_kind(name: str) -> PlantKind:
    return _lookup(PLANT_KINDS, name, "plant")


def estimator_kind(name: str) -> EstimatorKind:
    return _lookup(ESTIMATOR_KINDS, name, "estimator")


def controller_kind(name: str) -> ControllerKind:
    return _lookup(CONTROLLER_KINDS, name, "controller")


def gait_kind(name: str) -> GaitKind:
    return _lookup(GAIT_KINDS, name, "gait")
