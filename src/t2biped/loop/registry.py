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
    """``module:class`` of the plant on the stage loop (``from_config``)."""
    walk_factory: str
    """``module:class`` of its driver on the walk loop (``for_walk(params, dt, contact)``)."""
    tip_is_fall: bool
    """The foot is held flat by the model (welded), so a true ZMP off the sole is
    a tip and counts as a fall; False on a contact plant, where the CoP cannot
    leave the sole and a tip is measured (the foot turns). On the walk loop, a
    pulling foot or a foot's CoP off its sole is then its tip."""
    model_error: bool
    """Can draw a perturbed robot per run (``SimConfig.model_error``, ``payload``) on the paper's step."""
    text: str
    """How the reports name it."""
    walk_model_error: bool = True
    """The preview walk's plant of this kind is built from the run's perturbed robot
    (:func:`t2biped.walk.readings.plant_robot`; MuJoCo's MJCF from it, :mod:`t2biped.robot.mjcf`)."""
    exact_zero_noise: bool = False
    """A zero-variance noise reading adds exact zeros to its step, so at zero noise the three
    readings give the same record (checked by ``tests/test_experiments_chunks.py``; the grid
    then runs them once)."""


@dataclass(frozen=True)
class EstimatorKind:
    name: str
    filters: bool
    """An estimator at all (``none``: the loop reads the measurement)."""
    random: bool
    """Draws random numbers of its own (the particle filters): a run is then not
    deterministic even without noise."""
    text: str
    factory: str | None = None
    """``module:function`` ``(config, process, Q, R, x0, P0, seed) -> filter`` of its one-run
    filter on the stage loop (:func:`t2biped.loop.build.make_estimator`), None without one."""
    batch_factory: str | None = None
    """``module:function`` ``(process, Q, R, x0, P0, n_runs) -> filter`` of one filter for the
    whole batch (:mod:`t2biped.estimation.batch`, batch-size invariant), or None: the stage
    loop then runs one filter per run (the particle filters draw from per-run generators)."""
    walk_factory: str | None = None
    """``module:function`` ``(name, R, x0, P0, T, accel_std, q_variance, seed)`` of its estimator
    on the walk loop's 14 channels (:func:`t2biped.walk.sensing.make_walk_estimator`), None
    where it does not run on the walk."""
    paper_step: bool = True
    """Runs on the paper's step (the stage loop, :mod:`t2biped.estimation`)."""

    @property
    def batched(self) -> bool:
        """One filter for the whole batch on the stage loop."""
        return self.batch_factory is not None

    @property
    def walk(self) -> bool:
        """Runs on the preview walk (:mod:`t2biped.walk.sensing`, on its 14 channels)."""
        return self.walk_factory is not None


@dataclass(frozen=True)
class ControllerKind:
    name: str
    flc: str | None
    """``module:class`` of its fuzzy trunk compensation (T1FLC/T2FLC, built from a preset), or None."""
    pid: bool
    """The joints follow the PID baseline; otherwise computed torque (eq. 33)."""
    text: str
    paper_name: str
    """The paper's way of naming it (Table 3)."""
    walk: bool = True
    """Runs on the walk loop. The walk's joints are driven by the whole-body computed torque over
    the planned contact set, so a joint-space PID baseline is not offered there."""

    @property
    def fuzzy(self) -> bool:
        """Fuzzy trunk compensation (T1FLC/T2FLC), with a preset."""
        return self.flc is not None


@dataclass(frozen=True)
class GaitKind:
    name: str
    runner: str | None
    """``module:function`` ``(config, seed) -> RunRecord`` that runs this gait's walk by
    itself (the walk loop: floating base, whole-body control, two feet, a trunk IMU), or
    None for the stage loop (:mod:`t2biped.loop.lockstep`)."""
    text: str
    gait: str
    """``module:class`` of its :class:`~t2biped.gaits.base.Gait` (settings -> plan)."""
    plant: str
    """``t2biped run``'s default plant with this gait."""
    steps: int
    """``t2biped run``'s default number of steps."""
    preset: str
    """The fuzzy preset calibrated for it: ``run``'s default, what ``calibrate --gait`` writes."""
    calibrate: str
    """``module:function`` ``(out) -> path`` writing that preset (``t2biped calibrate``)."""
    report: str
    """``module:function`` of what ``t2biped run`` prints of its record (:mod:`t2biped.records.report`)."""
    readings: tuple[str, ...]
    """The noise readings it takes (``SimConfig.process_noise_on``)."""
    grid_readings: tuple[str, ...]
    """The readings ``t2biped walk`` runs by default."""
    compare_readings: tuple[str, ...]
    """The readings ``t2biped compare-types`` runs by default."""
    grid_presets: str
    """The presets ``t2biped walk`` runs by default."""
    grid: str | None = None
    """``module:function`` of its own ``t2biped walk`` grid, or None for the stage loop's
    (:func:`t2biped.experiments.walk.run_walk`)."""
    double_support: bool = False
    """Its records carry the margin in the support polygon of each sample (the stance sole,
    or the hull of both soles) and each planned foot's own margin (``foot_margin``): a foot
    whose own CoP leaves its sole tips as well (:func:`t2biped.records.metrics.run_metrics`)."""

    @property
    def walk_loop(self) -> bool:
        """Runs on a loop of its own (``runner``), not the stage loop."""
        return self.runner is not None


_ALL_READINGS = ("state", "model", "torque")

GAIT_KINDS: dict[str, GaitKind] = {
    "paper": GaitKind("paper", runner=None, text="the paper's single-support step (repeated with --steps)",
                      gait="t2biped.gaits.paper:PaperGait",
                      plant="rigid", steps=1, preset="calibrated", calibrate="t2biped.tuning.calibrate:write_calibrated",
                      report="t2biped.records.report:run_report", readings=_ALL_READINGS,
                      grid_readings=("model", "state"), compare_readings=("model", "state", "torque"),
                      grid_presets="paper,calibrated"),
    "preview": GaitKind("preview", runner="t2biped.walk.loop:preview_record",
                        text="ZMP preview control with double support (Kajita 2003)",
                        gait="t2biped.gaits.preview:PreviewGait",
                        plant="mujoco", steps=10, preset="walk", calibrate="t2biped.tuning.calibrate_walk:write_walk_preset",
                        report="t2biped.records.report:walk_report", readings=("model", "torque"),
                        grid_readings=("model", "torque"), compare_readings=("model", "torque"),
                        grid_presets="walk", grid="t2biped.experiments.walk_preview_grid:run_preview_walk",
                        double_support=True),
}

PLANT_KINDS: dict[str, PlantKind] = {
    "rigid": PlantKind("rigid", "t2biped.plants.rigid:RigidPlant", "t2biped.plants.rigid_walk:RigidWalkPlant",
                       tip_is_fall=True, model_error=True, exact_zero_noise=True,
                       text="the welded-foot plant (the paper's: the stance foot cannot tip or slide)"),
    "mujoco": PlantKind("mujoco", "t2biped.plants.mujoco:MujocoPlant", "t2biped.plants.mujoco_walk:MujocoWalkDriver",
                        tip_is_fall=False, model_error=False,
                        text="the MuJoCo contact plant (both feet on a floor; the ZMP is the measured centre "
                             "of pressure)"),
}
_WALK_FILTER = "t2biped.walk.sensing:walk_filter"
ESTIMATOR_KINDS: dict[str, EstimatorKind] = {
    "none": EstimatorKind("none", filters=False, random=False, text="no estimator (the raw measurement)",
                          walk_factory="t2biped.walk.sensing:raw_feedback"),
    "srukf": EstimatorKind("srukf", filters=True, random=False, text="SRUKF predictions",
                           factory="t2biped.loop.build:srukf", batch_factory="t2biped.loop.build:batch_srukf",
                           walk_factory=_WALK_FILTER),
    "ukf": EstimatorKind("ukf", filters=True, random=False, text="UKF predictions",
                         factory="t2biped.loop.build:ukf", batch_factory="t2biped.loop.build:batch_ukf",
                         walk_factory=_WALK_FILTER),
    "ekf": EstimatorKind("ekf", filters=True, random=False, text="EKF predictions",
                         factory="t2biped.loop.build:ekf", batch_factory="t2biped.loop.build:batch_ekf",
                         walk_factory=_WALK_FILTER),
    # on the preview walk 'pf' draws from the optimal proposal (t2biped.walk.sensing.WalkFilter)
    "pf": EstimatorKind("pf", filters=True, random=True, text="particle-filter predictions",
                        factory="t2biped.loop.build:particle_filter", walk_factory=_WALK_FILTER),
    "pf-optimal": EstimatorKind("pf-optimal", filters=True, random=True,
                                text="optimal-proposal particle-filter predictions",
                                factory="t2biped.loop.build:optimal_particle_filter"),
    # the preview walk's own (t2biped.walk.sensing; refused on the paper's step)
    "joint-kf": EstimatorKind("joint-kf", filters=True, random=False,
                              text="per-joint Kalman filter driven by the commanded acceleration",
                              walk_factory="t2biped.walk.sensing:joint_kf", paper_step=False),
}
CONTROLLER_KINDS: dict[str, ControllerKind] = {
    "pid": ControllerKind("pid", flc=None, pid=True, text="the PID baseline", paper_name="PID", walk=False),
    "ctc": ControllerKind("ctc", flc=None, pid=False, text="computed torque alone (no trunk control)",
                          paper_name="Computed torque, no trunk compensation"),
    "t1flc": ControllerKind("t1flc", flc="t2biped.fuzzy:T1FLC", pid=False, text="type-1 fuzzy trunk control",
                            paper_name="T1FLC"),
    "t2flc": ControllerKind("t2flc", flc="t2biped.fuzzy:T2FLC", pid=False, text="type-2 fuzzy trunk control",
                            paper_name="T2FLC"),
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
