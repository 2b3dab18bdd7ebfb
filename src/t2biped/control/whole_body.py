r"""Whole-body computed torque for a walk: eq. (33) generalized to the planned contact set.

Coordinates: the *walker* model (:func:`walker_model`), the stance-rooted
robot on the sagittal floating base of its stance sole: q = [x, z, pitch of
the stance sole point under the ankle, then the six joints of
:func:`t2biped.robot.model.stance_model`] (9), the same coordinates as the MuJoCo
plant's ``qpos`` (:mod:`t2biped.robot.mjcf`). On the welded plant the base is
simply held at the plan.

At every sample, with the plan's (q_r, v_r, a_r) (base and joints) and the
planned contact set C (the stance sole, and the swing sole in double
support; each a planar contact of three rows x, z, pitch at its sole point):

1. desired acceleration, joint PD plus feed-forward on all nine coordinates
   (the base rows track the stance foot's, hence the trunk's, planned pose):
   :math:`a_d = a_r + K_d (v_r - v) + K_p (q_r - q)`;
2. projection onto the contact set, weighted by the mass matrix:
   :math:`a = \arg\min (a - a_d)^T M (a - a_d)` subject to
   :math:`J_C a + \dot J_C v = 0`, that is
   :math:`a = a_d + M^{-1} J^T (J M^{-1} J^T)^{-1} (-\dot J v - J a_d)`
   (unweighted, the light legs' errors push the heavy trunk);
3. ground forces from the unactuated base rows, :math:`M_b a + h_b = J_b^T f`.
   In single support these three equations give f. In double support three
   more split it by the planned load share s of the swing-labelled foot:
   :math:`F_{x,sw} = s F_x`, :math:`F_{z,sw} = s F_z`, and the moments about
   each sole's centre in the ratio s : (1 - s) (so each foot's CoP stays at
   its sole centre when the total one follows the plan);
4. :math:`\tau = [M a + h - J^T f]_{joints}`.

Gains: about 2 Hz, critically damped (:class:`WholeBodyGains`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from ..errors import ParameterError
from ..robot.model import load_urdf, sagittal_base
from ..robot.params import DEFAULT_PARAMS, BipedParams
from ..robot.urdf import generate

__all__ = ["WholeBodyGains", "WholeBodyController", "walker_model", "SOLES"]

#: Frames of the two sole points (under each ankle) in the walker model.
SOLES = ("stance_sole", "swing_sole")
_PLANAR = [0, 2, 4]  # x, z, pitch rows of a 6D LOCAL_WORLD_ALIGNED Jacobian


@dataclass(frozen=True)
class WholeBodyGains:
    """PD of the whole-body computed torque."""

    frequency: float = 2.0
    """Natural frequency of the tracking error (Hz): Kp = (2 pi f)^2. About 2 Hz walks."""
    damping: float = 1.0
    """Damping ratio of the tracking error: Kd = 2 zeta (2 pi f)."""
    swing_ankle_frequency: float | None = None
    """Natural frequency of the swing ankle (Hz); None = ``frequency``. The
    60 g foot has 4e-5 kg m^2 about its ankle, so a torque held for 25 ms
    while the shank accelerates pitches it by milliradians a sample; a stiffer
    ankle keeps it flat for the landing at no cost in torque."""

    def __post_init__(self) -> None:
        for name in ("frequency", "damping", "swing_ankle_frequency"):
            v = getattr(self, name)
            if v is None and name == "swing_ankle_frequency":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"WholeBodyGains.{name} must be a finite number > 0, got {v!r}")

    def _f(self) -> np.ndarray:
        f = np.full(9, float(self.frequency))
        if self.swing_ankle_frequency is not None:
            f[8] = self.swing_ankle_frequency
        return f

    @property
    def kp(self) -> np.ndarray:
        """(9,) position gains of the walker coordinates (1/s^2)."""
        return (2 * math.pi * self._f()) ** 2

    @property
    def kd(self) -> np.ndarray:
        """(9,) rate gains (1/s)."""
        return 2 * self.damping * 2 * math.pi * self._f()


@lru_cache(maxsize=4)
def walker_model(params: BipedParams = DEFAULT_PARAMS) -> pin.Model:
    """Stance-rooted biped on the sagittal base (PX, PZ, RY) of its stance sole point (nq = nv = 9),
    with frames ``stance_sole`` and ``swing_sole`` at the sole points under the ankles."""

    model = load_urdf(generate(params, root="stance"), sagittal_base(), "base")
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity]), np.zeros(3))
    base = model.getJointId("base")
    model.addFrame(pin.Frame("stance_sole", base, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    ankle = model.getJointId("swing_ankle")
    model.addFrame(pin.Frame("swing_sole", ankle, pin.SE3(np.eye(3), np.array([0.0, 0.0, -params.ankle_height])),
                             pin.FrameType.OP_FRAME))
    return model


class WholeBodyController:
    """Whole-body computed torque on the walker model (see the module docstring)."""

    def __init__(self, params: BipedParams | None = None, gains: WholeBodyGains | None = None) -> None:
        self.params = DEFAULT_PARAMS if params is None else params
        self.gains = WholeBodyGains() if gains is None else gains
        self.model = walker_model(self.params)
        self.data = self.model.createData()
        self._frames = [self.model.getFrameId(n) for n in SOLES]
        self._centre = (self.params.toe_length - self.params.heel_length) / 2
        self.last_forces = np.full(6, np.nan)
        """Planned ground forces of the last call: [stance Fx, Fz, My, swing Fx, Fz, My] at the sole points."""
        self.last_acceleration = np.full(9, np.nan)

    def contact_terms(self, q: np.ndarray, v: np.ndarray, feet: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(J, Jd v) of the planar contacts of ``feet`` (0 stance, 1 swing), 3 rows each;
        kinematics must be current (call after :meth:`dynamics`)."""
        m, d = self.model, self.data
        J = np.zeros((3 * len(feet), m.nv))
        bias = np.zeros(3 * len(feet))
        for i, foot in enumerate(feet):
            f = self._frames[foot]
            J[3 * i:3 * i + 3] = pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[_PLANAR]
            acc = pin.getFrameClassicalAcceleration(m, d, f, pin.LOCAL_WORLD_ALIGNED)
            bias[3 * i:3 * i + 3] = (acc.linear[0], acc.linear[2], acc.angular[1])
        return J, bias

    def dynamics(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, h) at (q, v); also refreshes kinematics with zero acceleration (for Jd v) and Jacobians."""
        m, d = self.model, self.data
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(m, d, q, v, np.zeros(m.nv))
        pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        return M, h

    def __call__(self, q: np.ndarray, v: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray,
                 contacts: np.ndarray, share: float) -> np.ndarray:
        """Joint torques (6,) [N m] at the walker state (q, v) (9 each) for the plan sample
        (q_ref, v_ref, a_ref) (9 each), planned ``contacts`` (2,) bool [stance, swing] and
        load share ``share`` of the swing-labelled foot."""
        g = self.gains
        M, h = self.dynamics(q, v)
        a_des = a_ref + g.kd * (v_ref - v) + g.kp * (q_ref - q)
        feet = [i for i in (0, 1) if contacts[i]]
        if feet:
            J, jdv = self.contact_terms(q, v, feet)
            Minv_Jt = np.linalg.solve(M, J.T)
            lam = np.linalg.solve(J @ Minv_Jt, -jdv - J @ a_des)
            a = a_des + Minv_Jt @ lam
        else:
            J, a = np.zeros((0, 9)), a_des
        rhs = M @ a + h
        if len(feet) == 2:
            f = self._split(J, rhs[:3], share)
        elif feet:
            f = np.linalg.solve(J[:, :3].T, rhs[:3])
        else:
            f = np.zeros(0)
        forces = np.full(6, 0.0)
        for i, foot in enumerate(feet):
            forces[3 * foot:3 * foot + 3] = f[3 * i:3 * i + 3]
        self.last_forces, self.last_acceleration = forces, a
        return (rhs - J.T @ f)[3:]

    def _split(self, J: np.ndarray, base_rhs: np.ndarray, s: float) -> np.ndarray:
        d = self.data
        rows = np.zeros((6, 6))
        rows[:3] = J[:, :3].T
        rhs = np.zeros(6)
        rhs[:3] = base_rhs
        s = float(np.clip(s, 0.0, 1.0))
        # forces: swing = s * total
        for c in (0, 1):  # Fx, Fz
            rows[3 + c, c] = -s
            rows[3 + c, 3 + c] = 1.0 - s
        # moments about each sole centre: (1 - s) M_sw,c - s M_st,c = 0, with
        # M_c = M_p + (p - c)_z F_x - (p - c)_x F_z
        for i, frame in enumerate(self._frames):
            R = d.oMf[frame].rotation
            off = -(R @ np.array([self._centre, 0.0, 0.0]))  # p - c
            w = (1.0 - s) if i == 1 else -s
            rows[5, 3 * i + 0] += w * off[2]
            rows[5, 3 * i + 1] += -w * off[0]
            rows[5, 3 * i + 2] += w
        return np.linalg.solve(rows, rhs)
