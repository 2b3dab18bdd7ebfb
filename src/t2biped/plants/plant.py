r"""The plant: the true dynamics behind one call per sample, for a batch of runs.

The loop of Figure 2 (:mod:`t2biped.sim`) never integrates anything
itself. At sample :math:`k` it hands the plant the joint torque
:math:`\tau(k)` of every run of the batch; the plant holds it over
:math:`T` (zero-order hold), advances the true state to :math:`x(k+1)`
and reports what happened: the joint accelerations at the start of the
hold (from which the loop computes the true ZMP), the ground contact
(centre of pressure, ground reaction, stance-foot pose, heel and toe
contact) and whether the robot fell during the hold.

Every array has the batch of runs in its first axis (``B``). The joint
state is always :math:`x = [q, \dot q] \in \mathbb{R}^{12}` of the
stance-rooted model (:func:`t2biped.robot.model.stance_model`, joints in the
paper's Figure 3 order), whatever the plant's own coordinates are; a
contact plant adds the stance foot's pose in the world on top of it.

Concrete plants live beside this file: :mod:`.rigid` (the paper's: the
stance foot welded to the ground) and :mod:`.mujoco` (a contact
simulation in MuJoCo).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Plant", "PlantStep", "Exchange"]


@dataclass
class PlantStep:
    """What one held-torque sample did, per run (first axis: the batch, B).

    Quantities marked *start* are at the start of the hold, the state
    :math:`x(k)` with the new torque :math:`\\tau(k)` applied: they are what
    the record stores for sample k.
    """

    x: np.ndarray
    """(B, 12) joint state at the end of the hold, x(k+1) [rad, rad/s]."""
    acceleration: np.ndarray
    """(B, 6) *start*: joint accelerations [rad/s^2]."""
    cop: np.ndarray
    """(B, 2) *start*: centre of pressure of the ground contact, world (x, y) [m].
    On the rigid plant this is the ZMP of the welded model."""
    ground_force: np.ndarray
    """(B, 3) *start*: resultant ground reaction on the robot, world [N]."""
    foot_pose: np.ndarray
    """(B, 3) *start*: stance-foot sole frame in the world, (x [m], z [m], pitch [rad]);
    (stance ankle x, 0, 0) on the rigid plant."""
    heel_contact: np.ndarray
    """(B,) bool *start*: the heel edge of the stance sole touches the ground."""
    toe_contact: np.ndarray
    """(B,) bool *start*: the toe edge of the stance sole touches the ground."""
    fallen: np.ndarray
    """(B,) bool: the robot fell during this hold (see the plant's fall criterion)."""
    fall_offset: np.ndarray
    """(B,) seconds from the start of the hold to the detected fall; NaN where not fallen."""
    zmp: np.ndarray | None = None
    """(B, 2) *start*: the flat-foot ZMP of the plant's own model relative to
    the stance ankle, where the plant computes it (the rigid plant: its CoP),
    NaN where F_z <= 0; None
    lets the loop compute it from the joint state with the nominal model."""
    fall_cause: np.ndarray | None = None
    """(B,) str: why a run fell during this hold, in words ("" where it did not), where
    the plant knows; None: the plant's one criterion (see its docstring)."""
    support: np.ndarray | None = None
    """(B, 2) *start*: the support interval [back, front] along x relative to
    the stance ankle (m), where the plant measures it (a contact plant: the
    stance sole and any other loaded sole); None means the stance sole of
    sample 0, which is what the margin is taken against."""


@dataclass
class Exchange:
    """What a support exchange did, per run (NaN / 0 where the run was not exchanged)."""

    stance_x: np.ndarray
    """(B,) world x of the new stance ankle [m]."""
    energy_lost: np.ndarray
    """(B,) kinetic energy the touch-down dissipated [J] (NaN where the contacts did it)."""
    qd_jump: np.ndarray
    """(B, 6) joint-rate jump of the impact, old labels [rad/s] (NaN where the contacts did it)."""
    landing_height: np.ndarray
    """(B,) height of the landing sole above the ground at touch-down [m]."""
    landing_pitch: np.ndarray
    """(B,) pitch of the landing foot at touch-down [rad]."""
    pull_impulse: np.ndarray | None = None
    """(B, 2) where the plastic impact would have pulled on a foot, the normal impulses
    (landing, old stance) it would have applied [N s], recorded instead of applied (the
    velocity change is a correction); zeros where it pushes; None where the plant does not
    model the impact (a contact plant: the contacts did it)."""


class Plant(abc.ABC):
    r"""Abstract true dynamics of a batch of ``n_runs`` biped runs.

    Math: with the torque held over :math:`[t_k, t_k + T)`,

    .. math:: x(k+1) = \Phi_T(x(k), \tau(k)),

    :math:`\Phi_T` the plant's flow (the welded-foot ABA dynamics, or a
    contact simulation). A state disturbance (the ``state`` reading of the
    process noise) is added by :meth:`kick`; a torque disturbance (the
    ``torque`` reading) is simply part of the torque the caller passes.

    Units: SI (rad, rad/s, N m, N, m, s).
    """

    dt: float
    """Sample time T over which the torque is held [s]."""
    n_runs: int
    """Batch size B."""

    @classmethod
    def from_config(cls, config: Any, model: Any, n_runs: int, seeds: Any = None) -> "Plant":
        """The plant of a :class:`~t2biped.loop.config.SimConfig` for ``n_runs`` runs (``seeds``: the
        runs' seeds, for a plant that draws a robot per run). How the loop builds a plant of the
        registry (:data:`t2biped.loop.registry.PLANT_KINDS`); each plant implements it."""
        raise NotImplementedError(f"{cls.__name__} does not implement from_config")

    @abc.abstractmethod
    def reset(self, x0: np.ndarray) -> None:
        """Start every run at joint state ``x0`` (B, 12), stance foot flat on the ground."""

    @property
    @abc.abstractmethod
    def x(self) -> np.ndarray:
        """(B, 12) current joint state [q (rad), qd (rad/s)] (a copy)."""

    @abc.abstractmethod
    def step(self, tau: np.ndarray, active: np.ndarray | None = None) -> PlantStep:
        """Hold ``tau`` (B, 6) [N m] for T on the runs where ``active`` (B,) is True
        (default all); inactive runs keep their state and report NaN/False."""

    @abc.abstractmethod
    def kick(self, dx: np.ndarray) -> None:
        """Add ``dx`` (B, 12) to the joint state (an instantaneous state disturbance)."""

    @abc.abstractmethod
    def exchange(self, mask: np.ndarray) -> Exchange:
        """Support exchange at touch-down for the runs where ``mask`` (B,) is True:
        the swing foot becomes the stance foot, and :attr:`x` is from then on in
        the new stance model's coordinates (the mirror map of :mod:`t2biped.dynamics.exchange`)."""
