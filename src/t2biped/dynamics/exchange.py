"""Support exchange at touch-down: the impact of the landing foot and the
relabelling of the legs, and the same map for estimators.

A walk (:func:`t2biped.gaits.paper_walk.plan_walk`) is a chain of single-support
steps, each in the stance model's coordinates (:func:`t2biped.robot.model.stance_model`,
x = [q, qd], q = [stance ankle, knee, hip, swing hip, knee, ankle]). At
touch-down the swing foot lands flat; the exchange map takes the state just
before it (old stance labels) to the state just after it (new stance
labels):

    x+ = Delta(x-) = Pi [q-; qd+(q-, qd-)],

first the impact (positions unchanged, velocities jump), then the mirror Pi.

The mirror Pi (relabelling)
---------------------------
Joint angles are relative, so they do not depend on which link is the root;
only the labels and the sign convention change. The stance leg's chain is
reversed (q_stance_ankle = -q_l_ankle, etc., see
:func:`t2biped.robot.model.stance_to_floating`), the swing leg's is not. With the
trunk-rooted angles (h, k, a) of each leg, old stance = leg l, old swing =
leg r:

    q- = [-a_l, -k_l, -h_l, h_r, k_r, a_r],   q+ = [-a_r, -k_r, -h_r, h_l, k_l, a_l],

so q+_i = -q-_(5-i): Pi_q = -(the 6x6 reversal), the same on rates, and

    Pi = blockdiag(Pi_q, Pi_q)  (12 x 12),  Pi^2 = I,  Pi = Pi^T.

It keeps every link where it was (tested by FK) provided the landing foot
is flat: the new trunk pitch -(q3 + q4 + q5) equals the old q0 + q1 + q2
only when q0 + ... + q5 (the swing foot's pitch) is 0. The new stance frame
is the old one moved forward by the landing ankle's x (``stance_shift``).
The stance model always puts its stance leg at y = +hip_half_width, so the
lateral offsets of the legs swap sign at each exchange; the sagittal (x, z)
geometry, the only one the dynamics sees, is unchanged.

The impact
----------
Rigid, perfectly inelastic (restitution 0), instantaneous: the landing foot
gets a 6D contact (its whole spatial velocity goes to zero), the old stance
foot is released. In generalized coordinates v of a model whose stance foot
is free (the stance-rooted URDF on a free-flyer root, "released model"),
with J the landing foot's 6D Jacobian (rows 6; its planar rows x, z, pitch
are the only non-zero ones in motion),

    M (v+ - v-) = J^T Lambda,   J v+ = 0,
    v+ = (I - M^-1 J^T (J M^-1 J^T)^-1 J) v-,   Lambda = -(J M^-1 J^T)^-1 J v-.

Pinocchio's ``impulseDynamics`` (6D contact, LOCAL frame) solves it; the
kinetic energy lost is, since v+^T M (v+ - v-) = (J v+)^T Lambda = 0,

    E_lost = 1/2 v-^T M v- - 1/2 v+^T M v+ = 1/2 (v- - v+)^T M (v- - v+) >= 0.

Before the impact the old stance foot is at rest (v- = [0, qd-]). After it
the released foot moves with ``base_velocity``; the map assumes it needs no
impulse, i.e. it does not move into the ground: ``stance_lift`` (the lower
vertical velocity of its heel and toe) >= 0. A negative value calls for
contacts on the old stance foot as well: ``support`` picks the set of its
sole points that stay on the ground through the impact,

* "single": none (the foot is released; the default, and the only one with
  analytic derivatives);
* "toe" / "heel": that edge, a point contact (x, z held, the foot free to
  pivot about it);
* "flat": heel and toe (the foot stays flat and at rest);
* "auto": the first of these four whose impulses push (Lambda_z >= 0 at
  every held point) and whose released points do not move into the ground
  (a complementarity check, as in a rigid-body LCP with sticking friction).

Every set adds the held points' rows (x, z; for "flat" heel x, heel z, toe
z) to J. Measured on the default robot at the nominal touch-down pose,
hip at 0.1 m/s, the landing foot 0.1 m/s downward: released, the old foot
pitches toe-down (heel +0.020 m/s, toe -0.015 m/s); held flat, it would
need a pull (Lambda_z = -0.0048 N s); so "auto" picks "toe", a heel-off,
as in human walking.

Why a free-flyer root: ``pin.computeImpulseDynamicsDerivatives`` (pin 4.1)
gives a wrong d v+/dq on the trunk-rooted model's composite PX-PZ-RY base
(its base-pitch column comes out zero, errors up to 2 in the nominal
touch-down), while on a free-flyer root it matches central finite
differences to 1e-9. The free flyer lets the released foot move in 3D, but
every joint turns about y, so a 6D-fixed landing foot leaves only planar
motion: v+ equals the planar model's (tested against ``floating_model``).
Its ``ddq_dv`` holds d(v+ - v-)/dv-, not d v+/dv-.

On the nominal gait (quintic swing, linear hip) the swing foot lands at
rest, flat, at zero height: the impact is null (no impulse, no energy lost,
qd+ = qd-) and Pi x- is exactly the next step's planned start.

Estimator carry-over
--------------------
:func:`map_mean` applies Delta to a state or a batch of states (sigma
points, particles); :func:`exchange_jacobian` is d Delta / d x- (12 x 12),
analytic from Pinocchio's impulse derivatives:

    d Delta/d x- = [[Pi_q, 0], [Pi_q dqd+/dq, Pi_q dqd+/dqd]];

:func:`map_covariance` gives J P J^T and :func:`map_sqrt` a lower-triangular
square root of it from a QR of (J S)^T, for the SRUKF.

The map forgets one direction: the landing foot turning alone about its
ankle (qd5 with all else at rest) has generalized momentum J_foot^T h_foot,
which the contact impulse absorbs entirely, so d x+/d qd5- = 0 and J has
rank 11 (10 with "toe" or "heel", 9 with "flat"). A carried-over
covariance J P J^T is then singular: an estimator should add its process
noise (or some floor) after the exchange before factorizing it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
import pinocchio as pin

from ..errors import ParameterError, ShapeError
from ..robot.model import as_vector, load_urdf
from ..robot.params import DEFAULT_PARAMS, BipedParams
from ..robot.urdf import generate

#: Mirror on q (or qd): q+_i = -q-_(5-i), 6 x 6, an involution.
PI_Q: np.ndarray = -np.eye(6)[::-1]
PI_Q.setflags(write=False)
#: Mirror on x = [q, qd] (12 x 12): blockdiag(PI_Q, PI_Q).
PI: np.ndarray = np.kron(np.eye(2), PI_Q)
PI.setflags(write=False)

#: Name of the free-flyer root joint of the released model.
RELEASE_JOINT = "stance_release"
#: Free-flyer configuration putting the released model where the stance model is.
_IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
#: An impulse below this (N s) counts as none when its centre of pressure is reported.
_TINY_IMPULSE = 1e-12
#: The impact models of :func:`impact_map`.
SUPPORTS: tuple[str, ...] = ("single", "toe", "heel", "flat", "auto")
Support = Literal["single", "toe", "heel", "flat", "auto"]
#: Tolerance (m/s) on the released stance foot's vertical velocity in "auto".
AUTO_LIFT_TOL = 1e-9
#: Step of the central differences of the held-foot Jacobians (rad).
_FD_STEP = 1e-6


def _states(x: np.ndarray, name: str = "x") -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape[-1:] != (12,):
        raise ShapeError(f"{name} needs a last axis of 12 ([q, qd] of the stance model), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def mirror_q(q: np.ndarray) -> np.ndarray:
    """Joint angles (or rates) (..., 6) relabelled for the new stance leg: -q reversed."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise ShapeError(f"q needs a last axis of 6, got {q.shape}")
    return -q[..., ::-1]


def mirror_state(x: np.ndarray) -> np.ndarray:
    """Pi x for state(s) x (..., 12) = [q, qd]: both halves mirrored by :func:`mirror_q`.

    No impact: this is only the relabelling (exact when the swing foot is
    flat and at rest, as at the nominal touch-down).
    """
    x = _states(x)
    return np.concatenate([mirror_q(x[..., :6]), mirror_q(x[..., 6:])], axis=-1)


# --- the released model and its impact --------------------------------------

def released_model(params: BipedParams | None = None) -> pin.Model:
    """The stance-rooted robot with its stance foot free: the stance URDF on a
    free-flyer root joint ``stance_release`` (nq = 13, nv = 12). With the
    root at the identity pose and at rest it is the stance model."""
    p = DEFAULT_PARAMS if params is None else params
    model = load_urdf(generate(p, root="stance"), pin.JointModelFreeFlyer(), RELEASE_JOINT)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -p.gravity]), np.zeros(3))
    return model


class _Impact:
    """Released model, its data and the landing-foot contact (cached per params)."""

    def __init__(self, p: BipedParams):
        self.p = p
        self.model = released_model(p)
        self.data = self.model.createData()
        foot = self.model.frames[self.model.getFrameId("swing_foot")]
        # the contact point: on the sole, straight below the ankle axis
        sole = foot.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, -p.ankle_height]))
        contact = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, self.model, foot.parentJoint,
                                           sole, pin.ReferenceFrame.LOCAL)
        self.contacts = pin.StdVec_RigidConstraintModel()
        self.contacts.append(contact)
        self.contact_datas = pin.StdVec_RigidConstraintData()
        self.contact_datas.append(contact.createData())
        pin.initConstraintDynamics(self.model, self.data, self.contacts, self.contact_datas)
        # the 6 x 6 Delassus matrix is full rank: an exact solve, no proximal iterations
        self.prox = pin.ProximalSettings(1e-14, 0.0, 1)

    def solve(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_released, v-, v+) for a stance-model state, impulse in contact_datas[0]."""
        qe = np.concatenate([_IDENTITY_POSE, q])
        ve = np.concatenate([np.zeros(6), qd])
        vp = pin.impulseDynamics(self.model, self.data, qe, ve, self.contacts, self.contact_datas,
                                 0.0, self.prox).copy()
        return qe, ve, vp


@lru_cache(maxsize=8)
def _impact(params: BipedParams) -> _Impact:
    return _Impact(params)


#: Sole points of the old stance foot held by each ``support``, with the rows
#: (0: x, 1: z of the point's velocity) each adds to the constraint.
_HELD: dict[str, tuple[tuple[str, int], ...]] = {
    "single": (), "toe": (("stance_toe", 0), ("stance_toe", 1)),
    "heel": (("stance_heel", 0), ("stance_heel", 1)),
    "flat": (("stance_heel", 0), ("stance_heel", 1), ("stance_toe", 1)),
}


def _contact_solve(imp: "_Impact", q: np.ndarray, qd: np.ndarray, support: str
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v+, landing impulse (f_x, f_z, M_y) at the landing ankle, impulses on the
    held rows) by the Jacobian form of ``pin.impulseDynamics`` on the released
    model: landing foot 6D (LOCAL_WORLD_ALIGNED at its ankle) plus the rows of
    ``_HELD[support]``."""
    model, data = imp.model, imp.data
    qe = np.concatenate([_IDENTITY_POSE, q])
    ve = np.concatenate([np.zeros(6), qd])
    pin.computeJointJacobians(model, data, qe)
    pin.updateFramePlacements(model, data)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rows = [pin.getFrameJacobian(model, data, model.getFrameId("swing_foot"), lwa)]
    for frame, axis in _HELD[support]:
        J = pin.getFrameJacobian(model, data, model.getFrameId(frame), lwa)
        rows.append(J[[(0, 2)[axis]]])
    vp = pin.impulseDynamics(model, data, qe, ve, np.vstack(rows), 0.0, 0.0).copy()
    lam = data.impulse_c.copy()
    return vp, lam[[0, 2, 4]], lam[6:]


@dataclass(frozen=True)
class ImpactResult:
    """What one touch-down does (SI units; world axes; the old stance frame
    has its origin on the ground under the old stance ankle)."""

    x_post: np.ndarray
    """(12,) state just after the exchange, in the NEW stance model's
    coordinates: Pi [q-, qd+]."""
    qd_jump: np.ndarray
    """(6,) joint-rate jump qd+ - qd- (rad/s), in the OLD stance coordinates."""
    base_velocity: np.ndarray
    """(6,) spatial velocity [v, omega] of the released old stance foot just
    after the impact, at the old frame's origin (m/s, rad/s)."""
    support: str
    """Old stance foot: "single" (released), "toe", "heel" (pivot on it) or
    "flat" (held); what "auto" chose."""
    impulse: np.ndarray
    """(3,) planar impulse (Lambda_x, Lambda_z, M_y) of the ground on the
    landing foot at its sole point below the ankle (N s, N s, N m s);
    Lambda_z > 0 pushes up. (The 3D released model adds small roll and yaw
    moments that only hold the laterally offset legs in the plane.)"""
    stance_impulse: np.ndarray
    """(3,) the same on the old stance foot at its sole point below its ankle
    (the old frame's origin), the sum over its held points; zero for "single"."""
    kinetic_energy_pre: float
    """Kinetic energy just before the impact (J)."""
    energy_lost: float
    """KE- - KE+ = 1/2 (v- - v+)^T M (v- - v+) >= 0 (J)."""
    stance_lift: float
    """Lower vertical velocity of the old stance foot's released sole points
    (heel, toe) after the impact (m/s; 0 for "flat"): >= 0 if they leave the
    ground (or stay on it), < 0 if they would be driven in."""
    cop: float
    """Centre of pressure of the impulse, x from the landing ankle: -M_y /
    Lambda_z (m); NaN for a null impulse. Inside [-heel, toe] the landing
    foot does not tip."""
    stance_cop: float
    """The same for the old stance foot's impulse (NaN for "single" or a null impulse)."""
    stance_shift: float
    """x of the landing ankle in the old stance frame (m): how far the stance
    frame moves forward (0.1 m on the nominal gait)."""
    landing_height: float
    """Largest |z| of the landing heel and toe before the impact (m); 0 on a
    valid touch-down."""
    landing_pitch: float
    """Pitch of the landing foot, q0 + ... + q5 (rad); 0 when flat."""

    @property
    def x_pre_post(self) -> np.ndarray:
        """(12,) post-impact state in the OLD coordinates, [q-, qd+] = Pi x_post."""
        return PI @ self.x_post

    def problems(self, tol: float = 1e-9, params: BipedParams | None = None) -> list[str]:
        """What makes this single-contact, flat-foot impact unphysical; [] if nothing.

        Checks: the landing foot is on the ground and flat (to ``tol`` m and
        rad), the impulse pushes (Lambda_z >= -tol), its centre of pressure
        is on the sole, and the old stance foot is not driven into the
        ground (stance_lift >= -tol).
        """
        p = DEFAULT_PARAMS if params is None else params
        out = []
        if self.landing_height > tol:
            out.append(f"landing foot {self.landing_height:.3g} m off the ground")
        if abs(self.landing_pitch) > tol:
            out.append(f"landing foot not flat (pitch {self.landing_pitch:.3g} rad)")
        for name, imp, cop in (("landing", self.impulse, self.cop), ("old stance", self.stance_impulse,
                                                                     self.stance_cop)):
            if imp[1] < -tol:
                out.append(f"the ground would pull the {name} foot (Lambda_z = {imp[1]:.3g} N s)")
            if math.isfinite(cop) and not -p.heel_length - tol <= cop <= p.toe_length + tol:
                out.append(f"{name} impulse centre of pressure {cop:.3g} m off the sole: the foot would tip")
        if self.stance_lift < -tol:
            out.append(f"old stance foot driven into the ground at {self.stance_lift:.3g} m/s "
                       "(hold it: support='toe', 'heel', 'flat' or 'auto')")
        return out


def _cop(impulse: np.ndarray) -> float:
    return float(-impulse[2] / impulse[1]) if abs(impulse[1]) > _TINY_IMPULSE else float("nan")


def _check_support(support: str) -> None:
    if support not in SUPPORTS:
        raise ParameterError(f"support must be one of {SUPPORTS}, got {support!r}")


def impact_map(x_pre: np.ndarray, params: BipedParams | None = None,
               support: Support = "single") -> ImpactResult:
    """The touch-down of the swing foot for the pre-impact state x_pre (12,).

    x_pre is in the old stance model's coordinates, with the swing foot
    flat on the ground (not enforced; see ImpactResult.landing_height and
    problems()). ``support`` says which sole points of the old stance
    foot stay on the ground: "single" none (released), "toe", "heel",
    "flat" (both), or "auto", the first consistent one (module docstring).
    Returns the post-impact state in the
    NEW stance model's coordinates, x_post = Pi [q-, qd+], with the jump,
    the impulses and the energy lost (equations in the module docstring).
    """
    _check_support(support)
    p = DEFAULT_PARAMS if params is None else params
    x = as_vector(x_pre, 12, "x_pre")
    q, qd = x[:6], x[6:]
    imp = _impact(p)
    model, data = imp.model, imp.data
    qe, ve, vp = imp.solve(q, qd)
    cdata = imp.contact_datas[0]
    rotation = cdata.oMc1.rotation  # LOCAL contact frame -> world axes
    force, moment = rotation @ cdata.contact_force.linear, rotation @ cdata.contact_force.angular
    impulse = np.array([force[0], force[2], moment[1]])
    ke_pre = pin.computeKineticEnergy(model, data, qe, ve)
    ke_post = pin.computeKineticEnergy(model, data, qe, vp)
    pin.forwardKinematics(model, data, qe, vp)
    pin.updateFramePlacements(model, data)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    lift = min(pin.getFrameVelocity(model, data, model.getFrameId(f), lwa).linear[2]
               for f in ("stance_heel", "stance_toe"))
    height = max(abs(data.oMf[model.getFrameId(f)].translation[2]) for f in ("swing_heel", "swing_toe"))
    ankle = data.oMf[model.getFrameId("swing_foot")].translation.copy()
    common = dict(kinetic_energy_pre=float(ke_pre), stance_shift=float(ankle[0]),
                  landing_height=float(height), landing_pitch=float(q.sum()))
    if support == "single" or (support == "auto" and lift >= -AUTO_LIFT_TOL):
        return ImpactResult(
            x_post=np.concatenate([mirror_q(q), mirror_q(vp[6:])]), qd_jump=vp[6:] - qd,
            base_velocity=vp[:6].copy(), support="single", impulse=impulse, stance_impulse=np.zeros(3),
            energy_lost=float(ke_pre - ke_post), stance_lift=float(lift), cop=_cop(impulse),
            stance_cop=float("nan"), **common)
    candidates = ("toe", "heel", "flat") if support == "auto" else (support,)
    for held in candidates:
        vp, land, lam = _contact_solve(imp, q, qd, held)
        land[2] += p.ankle_height * land[0]  # moment about the sole point below the ankle
        # planar impulse on the old foot about its sole point O: (r x f)_y = -r_x f_z (r_z = 0)
        stance = np.zeros(3)
        for (frame, axis), value in zip(_HELD[held], lam):
            x_point = model.frames[model.getFrameId(frame)].placement.translation[0]
            stance[axis] += value
            if axis == 1:
                stance[2] -= x_point * value
        pin.forwardKinematics(model, data, qe, vp)
        pin.updateFramePlacements(model, data)
        free = [f for f in ("stance_heel", "stance_toe") if f not in {h for h, _ in _HELD[held]}]
        lift = min([pin.getFrameVelocity(model, data, model.getFrameId(f), lwa).linear[2] for f in free],
                   default=0.0)
        pushes = all(value >= -AUTO_LIFT_TOL for (_, axis), value in zip(_HELD[held], lam) if axis == 1)
        if support != "auto" or (pushes and lift >= -AUTO_LIFT_TOL) or held == candidates[-1]:
            break
    ke_post = pin.computeKineticEnergy(model, data, qe, vp)
    return ImpactResult(
        x_post=np.concatenate([mirror_q(q), mirror_q(vp[6:])]), qd_jump=vp[6:] - qd,
        base_velocity=vp[:6].copy(), support=held, impulse=land, stance_impulse=stance,
        energy_lost=float(ke_pre - ke_post), stance_lift=float(lift), cop=_cop(land),
        stance_cop=_cop(stance), **common)


def impact_velocity_derivatives(x_pre: np.ndarray, params: BipedParams | None = None,
                                support: Support = "single") -> tuple[np.ndarray, np.ndarray]:
    """(d qd+/d q-, d qd+/d qd-), each 6 x 6, in the OLD stance coordinates.

    "single": analytic, from ``pin.computeImpulseDynamicsDerivatives`` on
    the released model (joint block; its ``ddq_dv`` is d(v+ - v-)/dv-,
    hence the + I). With a held old foot ("toe", "heel", "flat"): qd+ is
    linear in qd-, so d qd+/d qd- is exact (the map of unit vectors), and
    d qd+/d q- is central differences (step 1e-6 rad). "auto" takes the
    branch :func:`impact_map` takes at x_pre.
    """
    _check_support(support)
    p = DEFAULT_PARAMS if params is None else params
    x = as_vector(x_pre, 12, "x_pre")
    if support == "auto":
        support = impact_map(x, p, "auto").support  # type: ignore[assignment]
    if support != "single":
        imp = _impact(p)

        def rates(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            return _contact_solve(imp, q, qd, support)[0][6:]
        dq, dv = np.zeros((6, 6)), np.zeros((6, 6))
        for i in range(6):
            e = np.eye(6)[i]
            dq[:, i] = (rates(x[:6] + _FD_STEP * e, x[6:]) - rates(x[:6] - _FD_STEP * e, x[6:])) / (2 * _FD_STEP)
            dv[:, i] = rates(x[:6], e)  # qd+ is linear in qd-: exact columns
        return dq, dv
    imp = _impact(p)
    imp.solve(x[:6], x[6:])
    pin.computeImpulseDynamicsDerivatives(imp.model, imp.data, imp.contacts, imp.contact_datas, 0.0, imp.prox)
    return imp.data.ddq_dq[6:, 6:].copy(), imp.data.ddq_dv[6:, 6:] + np.eye(6)


def exchange_jacobian(x_pre: np.ndarray, params: BipedParams | None = None,
                      support: Support = "single") -> np.ndarray:
    """d x_post / d x_pre (12 x 12) of the whole exchange (impact, then mirror):

        [[Pi_q, 0], [Pi_q dqd+/dq, Pi_q dqd+/dqd]]

    at x_pre (old stance coordinates) to x_post (new ones), for an EKF's
    covariance carry-over; see :func:`impact_velocity_derivatives` for how
    each ``support`` computes it.
    """
    dq, dv = impact_velocity_derivatives(x_pre, params, support)
    J = np.zeros((12, 12))
    J[:6, :6] = PI_Q
    J[6:, :6] = PI_Q @ dq
    J[6:, 6:] = PI_Q @ dv
    return J


# --- estimator carry-over ---------------------------------------------------
