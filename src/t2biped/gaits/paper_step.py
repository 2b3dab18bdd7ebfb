"""One walking step as in the paper, and the inverse kinematics behind it.

Single support of ``Tc = 1 s`` sampled every ``T = 0.025 s`` (41 samples),
stance foot flat on the ground. Positions are in the world frame of the
stance-rooted model (:func:`t2biped.robot.model.stance_model`): x forward, z up,
origin on the ground under the stance ankle, pitch about +y with positive
pitch turning +z toward +x.

The plan
--------
With tau = t / Tc in [0, 1] and a rest-to-rest profile s(tau) (s(0) = 0,
s(1) = 1, s'(0) = s'(1) = 0):

* hip:          x_h = hip_start + (hip_end - hip_start) s(tau),  z_h = hip_height
* swing ankle:  x_a = swing_start + (swing_end - swing_start) s(tau),
                z_a = ankle_height + swing_height b(tau)
* trunk pitch = trunk_pitch (0: upright), swing-foot pitch = 0 (sole
  parallel to the ground, so it lands flat).

``s`` is the minimum-jerk quintic 10 tau^3 - 15 tau^4 + 6 tau^5 by default
(zero velocity and acceleration at both ends: the robot starts and ends at
rest, as the paper's zero initial rates require) or the cubic
3 tau^2 - 2 tau^3 (zero velocity only). The lift ``b`` is a bump with
b(0) = b(1) = 0, b(1/2) = 1 and zero velocity at both ends: by default the
sextic 64 tau^3 (1 - tau)^3, which also has zero acceleration at both ends,
so that with the quintic the whole reference (angles, rates, accelerations)
is continuous at lift-off and touch-down; the quartic 16 tau^2 (1 - tau)^2
is the alternative (it starts with a jump of 32 swing_height / Tc^2 in the
vertical acceleration).

Both feet are then placed on the ground at both ends: the swing ankle at
(swing_start, h) and (swing_end, h), that is 0.1 m behind and ahead of the
stance ankle with the defaults, a 0.2 m step; the hip travels 0.1 m, from
above the stance heel (x = -0.03) to above the stance toe (x = +0.07) of the
default sole [-0.03, +0.07]. These are the travels the paper's fuzzy
universes imply (hip sets span about 0.1 m, swing-ankle sets 0.2 m). With
the defaults the step is periodic: at touch-down the hip is 0.03 m behind
the new stance ankle and the old one 0.1 m behind it, exactly the lift-off
geometry with the legs swapped, so the final q is the initial q mirrored
(q_end = -q_start reversed).

Many steps
----------
``GaitParams.steps`` > 1 asks :func:`plan_walk` for a walk: the one-step
plan repeated in each step's own stance frame (the gait is periodic there,
checked by :meth:`GaitParams.check_periodic`), world positions shifted by
the stance ankle, which advances ``step_advance`` = swing_end = 0.1 m per
step. Each touch-down is kept once, as the first sample of the step it
starts (after the support exchange of :mod:`t2biped.dynamics.exchange`); see
:class:`WalkPlan`.

Joint angles
------------
By the analytic two-link IK of :mod:`t2biped.gaits.leg_ik` (knee forward; the
formulas, the stance model's joints from the link pitches, and the analytic
rates and accelerations are in its docstring).

The trunk (the IK box of the paper's Figure 2)
----------------------------------------------
The fuzzy controller outputs a trunk-centroid position x_tc. The trunk CoM
sits l_c = trunk_com_fraction * trunk_length above the hip along the trunk,
so x_tc = x_hip + l_c sin theta and :func:`trunk_reference` returns
theta = asin((x_tc - x_hip) / l_c), saturated at +/- max_lean.
:func:`set_trunk_pitch` puts theta into a planned joint vector so that the
legs keep their planned absolute link pitches (hip and swing ankle stay on
the plan) and only the trunk leans.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal

import numpy as np

from ..choices import MAX_STEPS
from ..control.ik_box import (  # noqa: F401
    DEFAULT_MAX_LEAN,
    planar_fk,
    set_trunk_pitch,
    trunk_com_height,
    trunk_com_x,
    trunk_reference,
)
from ..errors import ParameterError
from ..robot.params import DEFAULT_PARAMS, BipedParams, reject_unknown_fields
from .base import Plan, sole_hull
from .leg_ik import _du, _u, joints_from_links, leg_fk, leg_ik, leg_ik_derivatives  # noqa: F401

Profile = Literal["quintic", "cubic"]
LiftProfile = Literal["sextic", "quartic"]

PROFILES: tuple[str, ...] = ("quintic", "cubic", "linear")
LIFT_PROFILES: tuple[str, ...] = ("sextic", "quartic")


#: Relative tolerance for step_time / dt to count as an integer.
_SAMPLE_TOL = 1e-9
#: Most samples of a planned walk (all steps): what a run file may hold
#: (:data:`t2biped.records.run_files.MAX_SAMPLES`), so a plan never outgrows its record.
MAX_WALK_SAMPLES = 1_000_000


@dataclass(frozen=True)
class GaitParams:
    """Every number of one single-support step (SI units; positions in the
    stance-rooted world frame, relative to the stance ankle)."""

    step_time: float = 1.0
    """Tc, duration of the single support phase (s). Paper: 1 s."""
    dt: float = 0.025
    """T, sampling period (s). Paper: 0.025 s; step_time / dt must be an
    integer, giving round(Tc / T) + 1 = 41 samples including both ends."""
    hip_start: float = -0.03
    """Hip x at t = 0 (m): above the stance heel of the default sole."""
    hip_end: float = 0.07
    """Hip x at t = Tc (m): above the stance toe; a 0.10 m hip travel, as the
    paper's hip universe (sets 0.028 to 0.129 m) implies."""
    hip_height: float = 0.265
    """Constant hip-axis height above the ground (m). With Table 1 legs
    (0.28 m hip to sole) the knees bend by at least 0.40 rad at the furthest
    reach (stance leg at t = Tc, swing leg at t = 0) and at most 0.68 rad
    (stance, hip above the ankle) and 1.04 rad (swing, mid-step lift): the
    leg Jacobians stay well away from the straight-knee singularity while
    the hip stays high (a deeper crouch costs knee torque). 0.2674 m would
    be the highest hip with a 0.3 rad minimum bend."""
    swing_start: float = -0.10
    """Swing-ankle x at lift-off (m): 0.1 m behind the stance ankle."""
    swing_end: float = 0.10
    """Swing-ankle x at touch-down (m): 0.1 m ahead; a 0.2 m travel, as the
    paper's swing-ankle universe (sets 0 to 0.2 m) implies."""
    swing_height: float = 0.02
    """Lift of the swing ankle above its ground height at mid-step (m); with
    the foot kept flat it is also the sole's clearance."""
    trunk_pitch: float = 0.0
    """Planned absolute trunk pitch (rad); 0 is upright. A controller changes
    it sample by sample through :func:`set_trunk_pitch`."""
    profile: str = "quintic"
    """Horizontal timing s(tau) of the swing ankle: "quintic" (minimum jerk,
    zero velocity and acceleration at both ends: the flat foot lifts off and
    lands at rest), "cubic" (zero velocity only) or "linear"."""
    hip_profile: str = "linear"
    """Horizontal timing of the hip: "linear" (default) moves it at the
    constant walking speed (hip_end - hip_start) / step_time = 0.1 m/s, as
    in steady walking, where the hip does not stop at every step; the
    trunk's inertia then adds no horizontal acceleration and the ZMP
    follows the CoM across the sole. "quintic" or "cubic" give a
    rest-to-rest step (a start or a stop): their 0.58 m/s^2 (quintic) peak
    hip acceleration moves the ZMP by about z/g * 0.58 = 0.016 m, behind
    the heel at the start and past the toe at the end of this 0.10 m sole."""
    lift_profile: str = "sextic"
    """Swing lift b(tau): "sextic" 64 tau^3 (1-tau)^3 (zero velocity and
    acceleration at both ends, matches the quintic) or "quartic"
    16 tau^2 (1-tau)^2 (zero velocity only)."""
    max_lean: float = DEFAULT_MAX_LEAN
    """Saturation of the trunk lean |theta| (rad) in :func:`trunk_reference`:
    0.5 rad moves the trunk CoM up to l_c sin 0.5 = 0.042 m off the hip
    vertical, more than the paper's trunk sets ask of it relative to the
    hip, while the trunk stays clear of the thighs."""
    steps: int = 1
    """Number of single-support steps of a walk (an int >= 1); 1 is the
    paper's single step. :func:`plan_step` always plans one step;
    :func:`plan_walk` plans ``steps`` of them, the legs swapping roles at
    every touch-down. With more than one step the gait must be periodic in
    the stance frame (see :meth:`check_periodic`)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("profile", "hip_profile", "lift_profile"):
                continue
            if f.name == "steps":
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                    raise ParameterError(f"GaitParams.steps must be an int >= 1, got {value!r}")
                if value > MAX_STEPS:
                    raise ParameterError(f"GaitParams.steps must be at most {MAX_STEPS}, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"GaitParams.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ParameterError(f"GaitParams.{f.name} must be finite, got {value!r}")
        for name in ("step_time", "dt", "hip_height"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"GaitParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.swing_height < 0:
            raise ParameterError(f"GaitParams.swing_height must be >= 0, got {self.swing_height!r}")
        if self.dt > self.step_time:
            raise ParameterError(f"GaitParams.dt must be <= step_time ({self.step_time!r}), got {self.dt!r}")
        ratio = self.step_time / self.dt
        if abs(ratio - round(ratio)) > _SAMPLE_TOL * max(1.0, ratio):
            # Otherwise the last sample would miss t = Tc (the touch-down).
            raise ParameterError(f"GaitParams.dt must divide step_time ({self.step_time!r}) "
                                 f"a whole number of times, got {self.dt!r} (ratio {ratio:.6g})")
        if not 0 < self.max_lean < math.pi / 2:
            raise ParameterError(f"GaitParams.max_lean must lie in (0, pi/2), got {self.max_lean!r}")
        if not abs(self.trunk_pitch) < math.pi / 2:
            raise ParameterError(f"GaitParams.trunk_pitch must lie in (-pi/2, pi/2), got {self.trunk_pitch!r}")
        for name in ("profile", "hip_profile"):
            if getattr(self, name) not in PROFILES:
                raise ParameterError(f"GaitParams.{name} must be one of {PROFILES}, got {getattr(self, name)!r}")
        if self.lift_profile not in LIFT_PROFILES:
            raise ParameterError(f"GaitParams.lift_profile must be one of {LIFT_PROFILES}, "
                                 f"got {self.lift_profile!r}")
        if self.walk_samples > MAX_WALK_SAMPLES:
            raise ParameterError(f"GaitParams: {self.steps} steps of {self.samples - 1} samples are "
                                 f"{self.walk_samples} samples, more than {MAX_WALK_SAMPLES} "
                                 "(use fewer steps or a longer dt)")
        if self.steps > 1:
            self.check_periodic()

    def check_periodic(self) -> None:
        """Raise ParameterError unless consecutive steps join without a jump.

        At touch-down the swing ankle (at ``swing_end``) becomes the new
        stance ankle, so the next step starts where this one ends only if,
        measured from the new stance ankle,

        * the old stance ankle is where a swing starts: -swing_end = swing_start;
        * the hip is where a step starts: hip_end - swing_end = hip_start;
        * the landing foot is at rest: ``profile`` is "quintic" or "cubic"
          (the "linear" one lands at (swing_end - swing_start) / step_time,
          while the new stance foot is welded at rest).

        The hip's velocity is then continuous too ("linear": the same
        constant speed; "quintic"/"cubic": zero at both ends). Called by
        ``__post_init__`` when ``steps > 1``; tolerance 1e-12 m.
        """
        tol = 1e-12
        if abs(self.swing_start + self.swing_end) > tol:
            raise ParameterError(
                f"GaitParams.swing_start must equal -swing_end for steps > 1 (the old stance ankle "
                f"becomes the next swing start), got swing_start={self.swing_start!r}, "
                f"swing_end={self.swing_end!r}")
        if abs(self.hip_end - self.swing_end - self.hip_start) > tol:
            raise ParameterError(
                f"GaitParams.hip_start must equal hip_end - swing_end for steps > 1 (the hip at "
                f"touch-down, seen from the new stance ankle), got hip_start={self.hip_start!r}, "
                f"hip_end - swing_end={self.hip_end - self.swing_end!r}")
        if self.profile == "linear":
            raise ParameterError("GaitParams.profile must be 'quintic' or 'cubic' for steps > 1: a "
                                 "'linear' swing lands at full speed on a foot that must be at rest")

    @property
    def samples(self) -> int:
        """Number of samples of one step, both ends included: round(Tc / T) + 1."""
        return int(round(self.step_time / self.dt)) + 1

    @property
    def times(self) -> np.ndarray:
        """Sample times k T, k = 0 .. samples - 1 (s); the last one is exactly Tc."""
        return np.linspace(0.0, self.step_time, self.samples)

    @property
    def walk_samples(self) -> int:
        """Samples of a walk of ``steps`` steps: steps (samples - 1) + 1 (each
        touch-down counted once, see :func:`plan_walk`); 41 for one step."""
        return self.steps * (self.samples - 1) + 1

    @property
    def step_advance(self) -> float:
        """World-x advance of the stance ankle per step (m): ``swing_end``
        (the landing ankle, measured from the stance ankle). 0.1 m by default."""
        return float(self.swing_end)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for JSON headers of run records."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "GaitParams":
        """Inverse of :meth:`to_dict`; unknown keys raise ParameterError."""
        reject_unknown_fields(cls, values)
        return cls(**values)

    def replace(self, **changes: Any) -> "GaitParams":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


DEFAULT_GAIT = GaitParams()


# --- time profiles -----------------------------------------------------------

def timing_profile(tau: np.ndarray, profile: str = "quintic") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, ds/dtau, d2s/dtau2) of the rest-to-rest profile at tau in [0, 1].

    quintic: s = 10 tau^3 - 15 tau^4 + 6 tau^5 (minimum jerk);
    cubic:   s = 3 tau^2 - 2 tau^3;
    linear:  s = tau (constant speed; not rest-to-rest).
    """
    tau = np.asarray(tau, dtype=float)
    if profile == "quintic":
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        ds = 30.0 * tau**2 * (1.0 - tau) ** 2
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    elif profile == "linear":
        s, ds, dds = tau.copy(), np.ones_like(tau), np.zeros_like(tau)
    elif profile == "cubic":
        s = tau**2 * (3.0 - 2.0 * tau)
        ds = 6.0 * tau * (1.0 - tau)
        dds = 6.0 - 12.0 * tau
    else:
        raise ParameterError(f"profile must be one of {PROFILES}, got {profile!r}")
    return s, ds, dds


def lift_profile(tau: np.ndarray, profile: str = "sextic") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(b, db/dtau, d2b/dtau2) of the unit swing bump at tau in [0, 1]; b(1/2) = 1.

    sextic:  b = 64 tau^3 (1 - tau)^3;  quartic: b = 16 tau^2 (1 - tau)^2.
    """
    tau = np.asarray(tau, dtype=float)
    w = tau * (1.0 - tau)  # b is a power of w; dw = 1 - 2 tau, ddw = -2
    dw = 1.0 - 2.0 * tau
    if profile == "sextic":
        b = 64.0 * w**3
        db = 192.0 * w**2 * dw
        ddb = 384.0 * w * dw**2 - 384.0 * w**2
    elif profile == "quartic":
        b = 16.0 * w**2
        db = 32.0 * w * dw
        ddb = 32.0 * dw**2 - 64.0 * w
    else:
        raise ParameterError(f"lift_profile must be one of {LIFT_PROFILES}, got {profile!r}")
    return b, db, ddb


# --- the step plan -----------------------------------------------------------

@dataclass(frozen=True)
class GaitPlan(Plan):
    """Joint and Cartesian references of one step at times ``t`` (N samples).

    Positions are (x, z) in metres in the stance-rooted world frame; joint
    arrays follow the stance model's order [stance ankle, knee, hip, swing
    hip, knee, ankle] (rad, rad/s, rad/s^2).

    The fields every plan carries (:class:`t2biped.gaits.base.Plan`) are
    filled from ``t``, ``gait`` and ``params`` when not given: single
    support throughout (``contacts`` [True, False], ``phase`` "single"),
    ``support`` the stance sole [-heel_length, toe_length] in the stance
    frame, and no ``exchange`` (a :class:`~t2biped.gaits.paper_walk.WalkPlan`
    flags its instantaneous ones). At the plan's last sample the swing foot
    touches the floor; the exchange that would follow is not part of a
    one-step plan, so ``contacts`` stays [True, False] there.
    """

    t: np.ndarray
    """(N,) times (s)."""
    q: np.ndarray
    """(N, 6) joint angles q_d."""
    qd: np.ndarray
    """(N, 6) joint rates qd_d (analytic)."""
    qdd: np.ndarray
    """(N, 6) joint accelerations qdd_d (analytic)."""
    hip: np.ndarray
    """(N, 2) hip position."""
    hip_d: np.ndarray
    """(N, 2) hip velocity."""
    hip_dd: np.ndarray
    """(N, 2) hip acceleration."""
    swing_ankle: np.ndarray
    """(N, 2) swing-ankle position."""
    swing_ankle_d: np.ndarray
    """(N, 2) swing-ankle velocity."""
    swing_ankle_dd: np.ndarray
    """(N, 2) swing-ankle acceleration."""
    gait: GaitParams = field(default=DEFAULT_GAIT)
    params: BipedParams = field(default=DEFAULT_PARAMS)
    contacts: np.ndarray = None  # type: ignore[assignment]
    """(N, 2) bool [stance, swing] foot on the floor: [True, False] (single support)."""
    support: np.ndarray = None  # type: ignore[assignment]
    """(N, 2) support polygon [x_min, x_max] (m), the stance sole [-heel_length, toe_length]
    in the stance frame (the frame the stance model's FK, and the loop's ZMP, use)."""
    phase: np.ndarray = None  # type: ignore[assignment]
    """(N,) str: "single"."""
    exchange: np.ndarray = None  # type: ignore[assignment]
    """(N,) bool: the support passed to the other foot just before this sample (never, in one step)."""

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        filled = {"contacts": lambda: np.tile(np.array([True, False]), (n, 1)),
                  "support": lambda: sole_hull(np.zeros(n), None, None, self.params),
                  "phase": lambda: np.full(n, "single"), "exchange": self._exchange}
        for name, make in filled.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, make())

    def _exchange(self) -> np.ndarray:
        return np.zeros(self.t.shape[0], dtype=bool)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def trunk_pitch(self) -> np.ndarray:
        """(N,) absolute trunk pitch q0 + q1 + q2 (rad)."""
        return self.q[:, :3].sum(axis=1)

    @property
    def swing_foot_pitch(self) -> np.ndarray:
        """(N,) absolute swing-foot pitch, the sum of all six angles (rad)."""
        return self.q.sum(axis=1)

    @property
    def knee_bend(self) -> np.ndarray:
        """(N, 2) knee flexion (rad) of [stance, swing] legs, both >= 0."""
        return np.stack([-self.q[:, 1], self.q[:, 4]], axis=1)


def cartesian_plan(t: np.ndarray | float, gait: GaitParams | None = None,
                   params: BipedParams | None = None) -> dict[str, np.ndarray]:
    """Hip and swing-ankle (x, z) positions, velocities, accelerations at times t.

    Keys ``hip``, ``hip_d``, ``hip_dd``, ``swing_ankle``, ``swing_ankle_d``,
    ``swing_ankle_dd``; each of shape t.shape + (2,). Times must lie in
    [0, step_time] (s).
    """
    g = DEFAULT_GAIT if gait is None else gait
    p = DEFAULT_PARAMS if params is None else params
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError("t contains NaN or inf")
    eps = 1e-12 * g.step_time
    if np.any(t < -eps) or np.any(t > g.step_time + eps):
        raise ValueError(f"t must lie in [0, step_time = {g.step_time:g}] s, got [{t.min():g}, {t.max():g}]")
    Tc = g.step_time
    tau = np.clip(t / Tc, 0.0, 1.0)
    s, ds, dds = timing_profile(tau, g.profile)
    h, dh, ddh = timing_profile(tau, g.hip_profile)
    b, db, ddb = lift_profile(tau, g.lift_profile)
    # Chain rule d/dt = (1/Tc) d/dtau.
    s_d, s_dd = ds / Tc, dds / Tc**2
    h_d, h_dd = dh / Tc, ddh / Tc**2
    zeros = np.zeros_like(tau)
    hx = g.hip_end - g.hip_start
    ax = g.swing_end - g.swing_start
    az = g.swing_height
    return {
        "hip": np.stack([g.hip_start + hx * h, zeros + g.hip_height], axis=-1),
        "hip_d": np.stack([hx * h_d, zeros], axis=-1),
        "hip_dd": np.stack([hx * h_dd, zeros], axis=-1),
        "swing_ankle": np.stack([g.swing_start + ax * s, p.ankle_height + az * b], axis=-1),
        "swing_ankle_d": np.stack([ax * s_d, az * db / Tc], axis=-1),
        "swing_ankle_dd": np.stack([ax * s_dd, az * ddb / Tc**2], axis=-1),
    }


def plan_at(t: np.ndarray | float, gait: GaitParams | None = None,
            params: BipedParams | None = None) -> GaitPlan:
    """The step's references at arbitrary times t in [0, step_time] (vectorized).

    ``t`` is flattened to (N,). Raises ValueError (naming the leg and time)
    if the hip height or step makes a point unreachable or a knee straight.
    """
    g = DEFAULT_GAIT if gait is None else gait
    p = DEFAULT_PARAMS if params is None else params
    if not isinstance(g, GaitParams):
        raise ParameterError(f"gait must be a GaitParams, got {type(g).__name__}")
    if not isinstance(p, BipedParams):
        raise ParameterError(f"params must be a BipedParams, got {type(p).__name__}")
    t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
    c = cartesian_plan(t, g, p)
    L1, L2 = p.thigh_length, p.shank_length
    stance_ankle = np.array([0.0, p.ankle_height])
    # Each leg as a chain hanging from the hip: target = its ankle - hip.
    legs = {
        "stance": (stance_ankle - c["hip"], -c["hip_d"], -c["hip_dd"]),
        "swing": (c["swing_ankle"] - c["hip"], c["swing_ankle_d"] - c["hip_d"],
                  c["swing_ankle_dd"] - c["hip_dd"]),
    }
    links: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for name, (d, dd, ddd) in legs.items():
        try:
            phi1, phi2 = leg_ik(d[:, 0], d[:, 1], L1, L2, what=f"{name} leg")
            phid, phidd = leg_ik_derivatives(phi1, phi2, dd, ddd, L1, L2, what=f"{name} leg")
        except ValueError as exc:
            raise ValueError(f"{exc} (t = {t.min():g} .. {t.max():g} s; "
                             f"check GaitParams.hip_height and the step lengths)") from exc
        links[name] = (np.stack([phi1, phi2], axis=-1), phid, phidd)
    theta = np.full_like(t, g.trunk_pitch)
    zero = np.zeros_like(t)  # the planned trunk pitch is constant
    q = joints_from_links(links["stance"][0], links["swing"][0], theta)
    qd = joints_from_links(links["stance"][1], links["swing"][1], zero)
    qdd = joints_from_links(links["stance"][2], links["swing"][2], zero)
    return GaitPlan(t=t, q=q, qd=qd, qdd=qdd, gait=g, params=p, **c)


def plan_step(gait: GaitParams | None = None, params: BipedParams | None = None) -> GaitPlan:
    """The step at its sample times k T, k = 0 .. N - 1 (N = 41 by default)."""
    g = DEFAULT_GAIT if gait is None else gait
    if not isinstance(g, GaitParams):
        raise ParameterError(f"gait must be a GaitParams, got {type(g).__name__}")
    return plan_at(g.times, g, params)
