r"""A walk by ZMP preview control (Kajita et al. 2003) with finite double support.

Why not the paper's hip trajectory: it moves the hip 0.1 m over a 0.1 m
sole at constant speed, so at each touch-down the CoM is about 3 cm behind
the new heel at 0.03 m/s and the robot cannot roll onto the new foot
(``docs/walking.md``). Here the centre of mass follows the ZMP reference
instead.

The plan, step by step
----------------------
1. **Footholds and phases.** Both ankles start side by side at x = 0
   (left foot = the stance-model's first stance foot). An initial standing
   phase (both feet down), then ``steps`` steps, each a single support of
   ``single_support`` s on the rear foot while the other swings to
   ``step_length`` ahead of it, and a double support of ``double_support``
   s; then a final standing phase. The first swing travels one step
   length (from beside the stance foot), the others two.
2. **ZMP reference** (x only: the model is sagittal): at ``zmp_offset``
   ahead of the stance ankle (default the sole centre) in single support,
   moved linearly from the rear to the front foot's point in double
   support; in the last double support it moves to the midpoint of the two
   feet and stays there. The planned load share of the front foot moves
   the same way, 0 -> 1 (0 -> 1/2 in the last double support), so each
   foot's own CoP stays at its sole centre. Standing side by side at the
   start, the stance foot takes the swing foot's half of the load over the
   last ``double_support`` of the initial stand (the ZMP stays put).
3. **Cart-table preview control** on a ``plan_dt`` grid: CoM state
   :math:`(c, \dot c, \ddot c)`, input the jerk, output
   :math:`p = c - (z_c / g)\,\ddot c`; the gains from the discrete
   Riccati equation of the error-integral system (Qe, R) and the preview
   gains over ``preview_time`` (:func:`preview_gains`, Katayama et al.
   1985 as used by Kajita 2003).
4. **Multibody CoM to hip.** Trunk upright (pitch ``trunk_pitch``), the
   multibody centre of mass (Pinocchio, all seven links) held at the
   cart's (x, ``com_height``): the hip solves the fixed point
   hip <- hip + (c_des - c(hip)) with both legs by closed-form IK.
5. **Swing foot**: x on the minimum-jerk quintic, z = ankle height +
   ``swing_lift`` * 64 tau^3 (1 - tau)^3, pitch 0: it lands flat with zero
   velocity and acceleration.
6. **Joints** by the analytic two-link IK of :mod:`t2biped.gaits.paper_step` (knee
   forward), rates and accelerations analytic from the hip's and ankle's
   (the hip's correction to the cart's CoM is differentiated on the grid
   by second-order differences).

The plan is sampled every ``sample_time`` (the paper's T = 25 ms).
Joint arrays are in the stance-model labels of the foot that carries the
robot at that sample (the rear foot through double support: the support
passes to the front foot at the end of double support, and that sample is
the first in the new labels, like the paper's exchange).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..robot.params import DEFAULT_PARAMS, BipedParams, reject_unknown_fields
from .base import Gait, Plan, sole_hull
from .paper_step import timing_profile
from .preview_body import _hip_and_lean, _joints, _segment_derivatives, hip_for_com  # noqa: F401
from .zmp_preview import cart_table_zmp, preview_gains, preview_track  # noqa: F401

__all__ = ["PreviewGaitParams", "PreviewPlan", "PreviewGait", "plan_preview_walk", "preview_gains",
           "preview_track", "cart_table_zmp"]

_GRID_TOL = 1e-9
#: Shapes of the swing lift, see :func:`lift_shape`.
LIFT_SHAPES = ("sextic", "liftoff")


@dataclass(frozen=True)
class PreviewGaitParams:
    """Every setting of the preview-control walk (SI units), each named.

    Defaults: the paper's step length (0.10 m) and single-support time
    (1 s); a double support of 0.25 s (our choice, see ``double_support``).
    """

    steps: int = 20
    """Number of steps (touch-downs) of the walk, >= 1."""
    step_length: float = 0.10
    """Distance between successive footholds (m). The paper's 0.10 m."""
    single_support: float = 1.0
    """Single-support time of each step (s). The paper's Tc = 1 s."""
    double_support: float = 0.25
    """Double-support time after each touch-down (s). Our choice: the ZMP has
    to travel one step length (0.10 m) from sole centre to sole centre;
    0.25 s (20 % of a 1.25 s step, about 1.5 LIPM time constants of the
    0.26 m cart) lets it do so without a jerk at the sole edges, and keeps
    the legs inside their reach. Without double support the CoP touches a
    sole edge at every exchange (issue 21). A multiple of ``sample_time``."""
    com_height: float = 0.26
    """Height of the centre of mass, held constant (m); 0.22-0.27 m walks."""
    swing_lift: float = 0.02
    """Peak lift of the swing sole above the floor (m)."""
    lift_profile: str = "sextic"
    """Shape of the lift (:func:`lift_shape`): "sextic" (zero velocity and
    acceleration at both ends) or "liftoff" (the same landing, but the foot
    leaves the floor with an upward acceleration)."""
    zmp_offset: float | None = None
    """ZMP reference ahead of the ankle in single support (m); None = the
    sole centre, (toe_length - heel_length) / 2 = 0.02 m."""
    trunk_pitch: float = 0.0
    """Absolute trunk pitch (rad); 0 = upright."""
    preview_time: float = 1.6
    """Preview horizon of the controller (s)."""
    qe: float = 1.0
    """Weight on the ZMP tracking error (Kajita 2003's Qe)."""
    r: float = 1e-6
    """Weight on the jerk input (Kajita 2003's R)."""
    plan_dt: float = 0.005
    """Planning grid of the preview controller (s); divides sample_time."""
    sample_time: float = 0.025
    """Output sampling, the paper's T (s)."""
    initial_standing: float = 1.0
    """Standing on both feet before the first lift-off (s)."""
    final_standing: float = 1.5
    """Standing on both feet after the last double support (s); the CoM
    comes to rest over the midpoint of the feet."""
    com_tolerance: float = 1e-10
    """Convergence of the CoM-to-hip fixed point (m)."""
    com_iterations: int = 60
    """Iteration limit of the CoM-to-hip fixed point."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "zmp_offset" and v is None:
                continue
            if f.name == "lift_profile":
                if v not in LIFT_SHAPES:
                    raise ParameterError(f"PreviewGaitParams.lift_profile must be one of {LIFT_SHAPES}, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"PreviewGaitParams.{f.name} must be a finite number, got {v!r}")
        if not isinstance(self.steps, int) or self.steps < 1:
            raise ParameterError(f"PreviewGaitParams.steps must be an integer >= 1, got {self.steps!r}")
        if not isinstance(self.com_iterations, int) or self.com_iterations < 1:
            raise ParameterError(f"PreviewGaitParams.com_iterations must be an integer >= 1, "
                                 f"got {self.com_iterations!r}")
        for name in ("step_length", "single_support", "com_height", "swing_lift", "preview_time", "qe", "r",
                     "plan_dt", "sample_time", "com_tolerance"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"PreviewGaitParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("double_support", "initial_standing", "final_standing"):
            if getattr(self, name) < 0:
                raise ParameterError(f"PreviewGaitParams.{name} must be >= 0, got {getattr(self, name)!r}")
        self._whole("sample_time", self.sample_time / self.plan_dt)
        for name in ("single_support", "double_support", "initial_standing", "final_standing"):
            self._whole(name, getattr(self, name) / self.sample_time)

    def _whole(self, name: str, ratio: float) -> None:
        if abs(ratio - round(ratio)) > _GRID_TOL * max(1.0, ratio):
            raise ParameterError(f"PreviewGaitParams.{name} must be a whole number of "
                                 f"{'plan_dt' if name == 'sample_time' else 'sample_time'} intervals, "
                                 f"ratio {ratio:.6g}")

    @property
    def step_time(self) -> float:
        """Time per step, single plus double support (s)."""
        return self.single_support + self.double_support

    @property
    def duration(self) -> float:
        """Length of the whole walk (s)."""
        return self.initial_standing + self.steps * self.step_time + self.final_standing

    def zmp_point(self, params: BipedParams) -> float:
        """ZMP reference ahead of the ankle in single support (m)."""
        return (params.toe_length - params.heel_length) / 2 if self.zmp_offset is None else float(self.zmp_offset)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "PreviewGaitParams":
        reject_unknown_fields(cls, values)
        return cls(**values)

    def replace(self, **changes: Any) -> "PreviewGaitParams":
        return replace(self, **changes)


# --- the cart-table preview controller ---------------------------------------

@dataclass(frozen=True)
class PreviewPlan(Plan):
    """The preview walk sampled every ``gait.sample_time`` (N samples).

    World frame: x forward, z up, origin on the floor under the first stance
    (left) ankle. Joint arrays are in the stance-model labels of the foot
    that carries the robot at that sample ([stance ankle, knee, hip, swing
    hip, knee, ankle]); the *swing*-labelled foot may be on the floor
    (double support): see ``contacts``. Foot index 0 is the left foot (the
    first stance foot), 1 the right. The fields every plan carries
    (:class:`t2biped.gaits.base.Plan`): ``support`` is in the world frame,
    so :attr:`support_origin` is the stance ankle's x, ``base[:, 0]``.
    """

    t: np.ndarray
    """(N,) time (s)."""
    q: np.ndarray
    """(N, 6) joint angles (rad), stance-model labels of that sample."""
    qd: np.ndarray
    """(N, 6) joint rates (rad/s)."""
    qdd: np.ndarray
    """(N, 6) joint accelerations (rad/s^2)."""
    base: np.ndarray
    """(N, 3) stance sole frame (the sole point under the stance ankle) in the
    world: (x, z, pitch) -- (ankle x, 0, 0): planned flat on the floor."""
    base_d: np.ndarray
    """(N, 3) its rates (zero: the stance foot does not move)."""
    base_dd: np.ndarray
    """(N, 3) its accelerations (zero)."""
    trunk: np.ndarray
    """(N, 3) trunk pose: hip axis (x, z) and absolute trunk pitch (m, rad)."""
    trunk_d: np.ndarray
    """(N, 3) its rates."""
    trunk_dd: np.ndarray
    """(N, 3) its accelerations."""
    com: np.ndarray
    """(N, 2) planned multibody CoM (x, z) (m)."""
    com_d: np.ndarray
    """(N, 2) CoM velocity (m/s)."""
    com_dd: np.ndarray
    """(N, 2) CoM acceleration (m/s^2)."""
    zmp_ref: np.ndarray
    """(N,) ZMP reference x (m)."""
    zmp_cart: np.ndarray
    """(N,) ZMP of the cart-table model the preview servo achieved (m)."""
    stance_foot: np.ndarray
    """(N,) int: the physical foot (0 left, 1 right) carrying the stance labels."""
    ankles: np.ndarray
    """(N, 2, 2) world ankle (x, z) of [stance-labelled, swing-labelled] foot."""
    ankles_d: np.ndarray
    """(N, 2, 2) ankle velocities."""
    contacts: np.ndarray
    """(N, 2) bool: [stance-labelled, swing-labelled] foot planned on the floor."""
    load_share: np.ndarray
    """(N,) planned fraction of the vertical ground force on the swing-labelled foot (0 in single support)."""
    support: np.ndarray
    """(N, 2) support polygon [x_min, x_max] (m): the stance sole, or the hull of both soles."""
    step_index: np.ndarray
    """(N,) int: the step in progress, 0 .. steps - 1 (-1 in the initial standing phase)."""
    exchange: np.ndarray
    """(N,) bool: the support passed to the front foot just before this sample
    (the sample is the first in the new labels)."""
    phase: np.ndarray
    """(N,) str: "stand", "single" or "double"."""
    gait: PreviewGaitParams
    params: BipedParams
    blend: np.ndarray | None = None
    """(N,) weight of the front (swing-labelled) foot's frame for a controller that
    blends the two feet's frames: the load share's ramp through smoothstep,
    end_share * smoothstep(share / end_share), zero slope and curvature at both
    ends of each double support (0 in single support)."""
    hip_upright: np.ndarray | None = None
    """(N,) hip x of the same plan with the trunk at ``gait.trunk_pitch`` (m): equal
    to ``trunk[:, 0]`` unless the plan carries a trunk lean."""

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def support_origin(self) -> np.ndarray:
        """(N,) world x of the stance ankle (m): the stance model's origin in the support frame."""
        return self.base[:, 0]

    @property
    def difference_step(self) -> float:
        """``gait.plan_dt`` (s): the hip's offset from the CoM (and a lean) are differentiated
        on the planning grid by second-order differences (module docstring, step 6)."""
        return float(self.gait.plan_dt)

    @property
    def x(self) -> np.ndarray:
        """(N, 12) planned joint state [q, qd]."""
        return np.concatenate([self.q, self.qd], axis=1)

    @property
    def touchdowns(self) -> np.ndarray:
        """Indices of the samples at which a swing foot lands: the first sample of
        double support or, without double support, the exchange sample (the
        landing foot takes the stance labels there)."""
        on = self.contacts[:, 1]
        before = np.concatenate([[True], on[:-1]])
        return np.flatnonzero((on & ~before) | (self.exchange & ~before))


def lift_shape(tau: np.ndarray, profile: str = "sextic") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(b, db/dtau, d2b/dtau2) of the swing lift, peak 1, zero at both ends.

    ``sextic``: 64 tau^3 (1 - tau)^3, zero velocity and acceleration at both
    ends. ``liftoff``: (3125 / 108) tau^2 (1 - tau)^3 (peak 1 at tau = 2/5):
    zero velocity at both ends, zero acceleration at touch-down, and an
    upward acceleration of 3125 / 54 lift / Tss^2 at lift-off (the unloaded
    foot leaves the floor at once instead of grazing it for a sample).
    """
    tau = np.asarray(tau, dtype=float)
    if profile == "sextic":
        c, m = 64.0, 3
    elif profile == "liftoff":
        c, m = 3125.0 / 108.0, 2
    else:
        raise ParameterError(f"lift profile must be one of {LIFT_SHAPES}, got {profile!r}")
    u = 1.0 - tau
    b = c * tau ** m * u ** 3
    bd = c * (m * tau ** (m - 1) * u ** 3 - 3 * tau ** m * u ** 2)
    bdd = c * (m * (m - 1) * tau ** (m - 2) * u ** 3 - 6 * m * tau ** (m - 1) * u ** 2 + 6 * tau ** m * u)
    return b, bd, bdd


def _share_ramp(elapsed: np.ndarray, duration: float) -> np.ndarray:
    """0 -> 1 linearly over a double support of ``duration`` (1 at its end, the
    lift-off sample: the rear foot still carries one sample's worth of the ramp,
    T / duration of the load, at the last double-support sample; unloading it
    fully one sample early leaves a foot with ~0 N whose CoP is undefined)."""
    if duration <= 0:
        return np.where(elapsed >= 0, 1.0, 0.0)
    return np.clip(elapsed / duration, 0.0, 1.0)


def smoothstep(x):
    """x^3 (10 - 15 x + 6 x^2) on [0, 1]: 0 -> 1 with zero slope and curvature at both ends."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _timeline(g: PreviewGaitParams, params: BipedParams, t: np.ndarray) -> dict[str, np.ndarray]:
    """Footholds, phases, swing trajectory, ZMP reference and load share at times t."""
    L, Tss, Tds = g.step_length, g.single_support, g.double_support
    c = g.zmp_point(params)
    h = params.ankle_height
    n = t.shape[0]
    eps = 1e-9
    stance = np.zeros(n, int)
    step = np.full(n, -1)
    phase = np.full(n, "stand", dtype=object)
    st_x = np.zeros(n)
    sw = np.zeros((n, 2))
    sw_d = np.zeros((n, 2))
    sw_dd = np.zeros((n, 2))
    share = np.zeros(n)
    blend = np.zeros(n)
    zref = np.full(n, c)
    sw[:, 1] = h
    # Step s (0-based): stance foot s % 2 at x = s L (0 for s = 0), the swing
    # foot from (s - 1) L (0 for s = 0) to (s + 1) L ... except the first
    # swing starts beside the stance foot.
    foot_x = lambda s: max(s, 0) * L  # noqa: E731 - ankle x of the foot that stands in step s
    t0 = g.initial_standing
    for s in range(g.steps):
        ts = t0 + s * g.step_time
        in_ss = (t >= ts - eps) & (t < ts + Tss - eps)
        in_ds = (t >= ts + Tss - eps) & (t < ts + g.step_time - eps)
        if s == g.steps - 1:
            in_ds = t >= ts + Tss - eps  # the last double support runs into the final stand
        xs, x_from, x_to = foot_x(s), foot_x(s - 1), foot_x(s + 1)
        m = in_ss | in_ds
        stance[m], step[m], st_x[m] = s % 2, s, xs
        tau = np.clip((t[in_ss] - ts) / Tss, 0.0, 1.0)
        sx, sxd, sxdd = timing_profile(tau, "quintic")
        b, bd, bdd = lift_shape(tau, g.lift_profile)
        sw[in_ss] = np.stack([x_from + (x_to - x_from) * sx, h + g.swing_lift * b], axis=1)
        sw_d[in_ss] = np.stack([(x_to - x_from) * sxd / Tss, g.swing_lift * bd / Tss], axis=1)
        sw_dd[in_ss] = np.stack([(x_to - x_from) * sxdd / Tss ** 2, g.swing_lift * bdd / Tss ** 2], axis=1)
        phase[in_ss] = "single"
        zref[in_ss] = xs + c
        sw[in_ds] = (x_to, h)
        phase[in_ds] = "double"
        last = s == g.steps - 1
        end_share = 0.5 if last else 1.0
        lam = np.clip((t[in_ds] - ts - Tss) / Tds, 0.0, 1.0) if Tds > 0 else np.ones(int(in_ds.sum()))
        if last:
            phase[in_ds & (t >= ts + g.step_time - eps)] = "stand"
        share[in_ds] = end_share * _share_ramp(t[in_ds] - ts - Tss, Tds)
        blend[in_ds] = end_share * smoothstep(_share_ramp(t[in_ds] - ts - Tss, Tds))
        zref[in_ds] = xs + c + (x_to - xs) * end_share * lam
    before = t < t0 - eps
    sw[before] = (0.0, h)
    # standing side by side: half the load on each foot, handed to the stance
    # foot over the last double_support of the stand (the ZMP does not move:
    # both soles are at the same x)
    share[before] = 0.5 * (1.0 - _share_ramp(t[before] - (t0 - Tds), Tds))
    blend[before] = 0.5 * (1.0 - smoothstep(_share_ramp(t[before] - (t0 - Tds), Tds)))
    return {"stance": stance, "step": step, "phase": phase, "stance_x": st_x, "swing": sw, "swing_d": sw_d,
            "swing_dd": sw_dd, "share": share, "blend": blend, "zmp_ref": zref}


def plan_preview_walk(gait: PreviewGaitParams | None = None, params: BipedParams | None = None,
                      lean=None) -> PreviewPlan:
    """Plan the preview-control walk (see the module docstring).

    ``lean``: None (the trunk at ``gait.trunk_pitch``), or a callable
    ``lean(frames) -> theta`` giving the absolute trunk pitch (rad, (K,))
    on the planning grid from ``frames`` = {"hip": (K, 2) world hip,
    "stance_x": (K,) stance ankle x, "swing": (K, 2) swing ankle, "blend":
    (K,) the weight of the front foot's frame (``PreviewPlan.blend``)}, the
    frames of the upright plan. The hip is then solved per grid point so the multibody CoM (trunk
    leaning) stays on the cart: the ZMP of the cart-table stays where the
    cart puts it. The pitch's rate and acceleration enter qd, qdd through the
    stance and swing hip joints, differentiated on the grid like the hip's
    CoM correction; ``hip_upright`` keeps the upright plan's hip x.
    """
    g = PreviewGaitParams() if gait is None else gait
    p = DEFAULT_PARAMS if params is None else params
    dt = g.plan_dt
    K = int(round(g.duration / dt)) + 1
    t = np.arange(K) * dt
    tl = _timeline(g, p, t)
    states, zmp = preview_track(tl["zmp_ref"], dt, g.com_height, p.gravity, g.qe, g.r, g.preview_time)
    com = np.stack([states[:, 0], np.full(K, g.com_height)], axis=1)
    com_d = np.stack([states[:, 1], np.zeros(K)], axis=1)
    com_dd = np.stack([states[:, 2], np.zeros(K)], axis=1)
    hip, theta, upright = _hip_and_lean(g, p, tl, com, lean)
    # The hip's offset from the CoM moves with the legs; differentiate it on the
    # grid (second order), piecewise between support exchanges.
    delta_d, delta_dd = _segment_derivatives(hip - com, tl["stance"], dt)
    hip_d, hip_dd = com_d + delta_d, com_dd + delta_dd
    every = int(round(g.sample_time / dt))
    pick = np.arange(0, K, every)
    N = pick.size
    if lean is None:  # bit for bit the upright plan: a scalar pitch, zero pitch rates
        pitch, pitch_d, pitch_dd = g.trunk_pitch, 0.0, 0.0
    else:
        pitch_d, pitch_dd = (d[pick] for d in _segment_derivatives(theta, tl["stance"], dt))
        pitch = theta[pick]
    q, qd, qdd = _joints(p, hip[pick], tl["stance_x"][pick], tl["swing"][pick], pitch, hip_d[pick], hip_dd[pick],
                         tl["swing_d"][pick], tl["swing_dd"][pick], pitch_d, pitch_dd)
    stance = tl["stance"][pick]
    phase = tl["phase"][pick].astype(str)
    st_x = tl["stance_x"][pick]
    sw = tl["swing"][pick]
    on_floor = np.abs(sw[:, 1] - p.ankle_height) < 1e-12
    contacts = np.stack([np.ones(N, bool), (phase != "single") & on_floor], axis=1)
    support = sole_hull(st_x, sw[:, 0], contacts[:, 1], p)
    exchange = np.concatenate([[False], np.diff(stance) != 0])
    zeros3 = np.zeros((N, 3))
    ankles = np.stack([np.stack([st_x, np.full(N, p.ankle_height)], 1), sw], axis=1)
    ankles_d = np.stack([np.zeros((N, 2)), tl["swing_d"][pick]], axis=1)
    return PreviewPlan(
        t=t[pick], q=q, qd=qd, qdd=qdd,
        base=np.stack([st_x, np.zeros(N), np.zeros(N)], 1), base_d=zeros3.copy(), base_dd=zeros3.copy(),
        trunk=np.column_stack([hip[pick], np.broadcast_to(pitch, (N,))]),
        trunk_d=np.column_stack([hip_d[pick], np.broadcast_to(pitch_d, (N,))]),
        trunk_dd=np.column_stack([hip_dd[pick], np.broadcast_to(pitch_dd, (N,))]),
        com=com[pick], com_d=com_d[pick], com_dd=com_dd[pick], zmp_ref=tl["zmp_ref"][pick], zmp_cart=zmp[pick],
        stance_foot=stance, ankles=ankles, ankles_d=ankles_d, contacts=contacts,
        load_share=np.where(contacts[:, 1], tl["share"][pick], 0.0), support=support,
        step_index=tl["step"][pick], exchange=exchange, phase=phase, gait=g, params=p,
        blend=np.where(contacts[:, 1], tl["blend"][pick], 0.0), hip_upright=upright[pick, 0])


class PreviewGait(Gait):
    """The preview-control walk as a :class:`~t2biped.gaits.base.Gait` (upright trunk: the plan
    without a ``lean``; :mod:`t2biped.walk.loop` runs it with its own loop).

    Promises the planned multibody ZMP inside the support polygon at every sample
    (:meth:`zmp_in_support`): the ZMP reference sits ``zmp_offset`` ahead of the stance
    ankle (the sole centre by default) and moves from sole to sole only in double support,
    and the preview servo tracks it within 7 mm on the defaults (docs/walking.md); a
    ``zmp_offset`` within that of a sole edge could break the promise.
    """

    name = "preview"
    settings_type = PreviewGaitParams

    @classmethod
    def from_config(cls, config: Any) -> "PreviewGait":
        """``config.preview`` with ``config.gait.steps`` steps, as :func:`t2biped.walk.loop.preview_record`."""
        return cls(config.preview.replace(steps=int(config.gait.steps)))

    def plan(self, params: BipedParams) -> PreviewPlan:
        """:func:`plan_preview_walk` of the settings for the robot ``params``."""
        return plan_preview_walk(self.settings, self.robot(params))

    def zmp_in_support(self, plan: Plan) -> np.ndarray:
        return np.ones(plan.t.shape[0], dtype=bool)
