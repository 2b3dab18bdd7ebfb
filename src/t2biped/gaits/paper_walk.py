"""A walk of many steps: the paper's periodic step repeated, each in its own stance frame.

:func:`plan_walk` and :class:`WalkPlan` (re-exported by :mod:`t2biped.gaits.paper_step`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..robot.params import BipedParams
from .paper_step import DEFAULT_GAIT, GaitParams, GaitPlan, plan_step

__all__ = ["WalkPlan", "plan_walk", "LEGS"]


#: Index of the legs in :attr:`WalkPlan.ankles` and :attr:`WalkPlan.stance_leg`:
#: 0 = the leg that stands first (``l_`` of the trunk-rooted model), 1 = the other.
LEGS: tuple[str, str] = ("l", "r")


@dataclass(frozen=True, kw_only=True)
class WalkPlan(GaitPlan):
    """References of a walk of ``gait.steps`` steps (N = gait.walk_samples samples).

    Joint arrays (rad, rad/s, rad/s^2) are in the stance-model coordinates
    of the step in progress: [stance ankle, knee, hip, swing hip, knee,
    ankle] of *its* stance leg, so the same one-step plan repeats every step.
    Positions are (x, z) in metres in the **world** frame: origin on the
    ground under the first stance ankle, x forward. Step s stands on the
    ankle at world x = s * gait.step_advance (0, 0.1, 0.2, ... m), so
    world = stance-frame + (stance_ankle_x, 0); velocities and
    accelerations are the same in both frames (the offset is constant
    within a step).

    Exchange convention: step s covers t_step = 0 .. Tc; the touch-down
    that ends step s is the same instant as the lift-off that starts step
    s + 1, and it is kept **once, as the first sample of step s + 1**
    (t_step = 0, new stance labels, i.e. after the support exchange). Only
    the walk's very last sample belongs to the last step at t_step = Tc.
    So sample k belongs to step min(k // (n - 1), steps - 1), with n =
    gait.samples, and N = steps (n - 1) + 1. A controller acting on the
    interval after sample k thus always finds the reference of the stance
    leg it will stand on. With one step the arrays are exactly
    :func:`plan_step`'s. The :class:`GaitPlan` fields hold the walk (hip and
    swing ankle in the world frame); three fields are added.

    The plan's contacts, support and phase (:class:`t2biped.gaits.base.Plan`)
    are the step's: single support on the stance sole, ``support`` in the
    frame the step is expressed in (its stance frame, as q: add
    ``stance_ankle_x`` for the world), ``exchange`` True at the first sample
    of every step after the first (the exchange is instantaneous: no double
    support).
    """

    t_step: np.ndarray
    """(N,) time since the current step's lift-off (s), in [0, Tc]; ``t`` is the walk time s Tc + t_step."""
    step_index: np.ndarray
    """(N,) int, the current step s = 0 .. steps - 1."""
    stance_ankle_x: np.ndarray
    """(N,) world x of the current stance ankle, s * step_advance (m)."""

    def _exchange(self) -> np.ndarray:
        out = np.zeros(self.t.shape[0], dtype=bool)
        out[self.exchanges] = True
        return out

    @property
    def stance_ankle(self) -> np.ndarray:
        """(N, 2) world position of the current stance ankle (m)."""
        return np.stack([self.stance_ankle_x, np.full_like(self.stance_ankle_x, self.params.ankle_height)], 1)

    @property
    def offset(self) -> np.ndarray:
        """(N, 2) world minus stance-frame position: (stance_ankle_x, 0) (m)."""
        return np.stack([self.stance_ankle_x, np.zeros_like(self.stance_ankle_x)], 1)

    @property
    def hip_local(self) -> np.ndarray:
        """(N, 2) hip in the current stance frame (what the stance model's FK gives)."""
        return self.hip - self.offset

    @property
    def swing_ankle_local(self) -> np.ndarray:
        """(N, 2) swing ankle in the current stance frame."""
        return self.swing_ankle - self.offset

    @property
    def stance_leg(self) -> np.ndarray:
        """(N,) int, which physical leg stands (index into :data:`LEGS`):
        step_index % 2, the legs alternating."""
        return self.step_index % 2

    @property
    def ankles(self) -> np.ndarray:
        """(N, 2, 2) world (x, z) of the physical ankles [leg 0, leg 1] (m),
        whichever is standing: continuous across every exchange."""
        out = np.empty((len(self), 2, 2))
        rows = np.arange(len(self))
        out[rows, self.stance_leg] = self.stance_ankle
        out[rows, 1 - self.stance_leg] = self.swing_ankle
        return out

    @property
    def exchanges(self) -> np.ndarray:
        """(steps - 1,) sample indices of the touch-downs inside the walk,
        s (n - 1) for s = 1 .. steps - 1 (each the first sample of step s)."""
        return np.arange(1, self.gait.steps) * (self.gait.samples - 1)


def plan_walk(gait: GaitParams | None = None, params: BipedParams | None = None) -> WalkPlan:
    """The walk of ``gait.steps`` steps at its sample times (see :class:`WalkPlan`).

    Every step repeats :func:`plan_step` in its own stance frame; world
    positions add the stance ankle's x, s * gait.step_advance. Sample k of
    the walk is sample k - s (n - 1) of step s = min(k // (n - 1), steps - 1),
    each touch-down kept once as the first sample of the step it starts.
    With ``steps = 1`` every array equals plan_step's bit for bit. The
    periodicity that makes the world geometry continuous at each exchange
    is checked by :meth:`GaitParams.check_periodic` (for steps > 1).
    """
    g = DEFAULT_GAIT if gait is None else gait
    if not isinstance(g, GaitParams):
        raise ParameterError(f"gait must be a GaitParams, got {type(g).__name__}")
    one = plan_step(g, params)
    n, steps = g.samples, g.steps
    N = g.walk_samples
    k = np.arange(N)
    step_index = np.minimum(k // (n - 1), steps - 1)
    local = k - step_index * (n - 1)  # sample of the one-step plan
    stance_x = step_index * g.step_advance
    later = step_index > 0  # step 0 is left untouched, so steps = 1 is plan_step bit for bit

    def shifted(a: np.ndarray, by: np.ndarray) -> np.ndarray:
        out = a[local]  # fancy indexing: a copy
        out[later, ..., 0] += by[later]
        return out

    t = one.t[local]
    t[later] += step_index[later] * g.step_time
    return WalkPlan(
        t=t, t_step=one.t[local], step_index=step_index, stance_ankle_x=stance_x.astype(float),
        q=one.q[local], qd=one.qd[local], qdd=one.qdd[local],
        hip=shifted(one.hip, stance_x), hip_d=one.hip_d[local], hip_dd=one.hip_dd[local],
        swing_ankle=shifted(one.swing_ankle, stance_x), swing_ankle_d=one.swing_ankle_d[local],
        swing_ankle_dd=one.swing_ankle_dd[local], gait=g, params=one.params)
