"""The trunk of the paper's Figure 2 "IK box": from a trunk-centroid target to the trunk lean, and
the lean into a planned joint vector; the planar forward kinematics of the stance-rooted model.

The trunk CoM sits l_c = trunk_com_fraction * trunk_length above the hip along the trunk, so
x_tc = x_hip + l_c sin theta and :func:`trunk_reference` returns theta = asin((x_tc - x_hip) / l_c),
saturated at +/- max_lean (rad). :func:`set_trunk_pitch` puts theta into a planned joint vector so
that the legs keep their planned absolute link pitches and only the trunk leans.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError, ShapeError
from ..gaits.leg_ik import _u, leg_fk
from ..robot.params import DEFAULT_PARAMS, BipedParams

__all__ = ["DEFAULT_MAX_LEAN", "trunk_com_height", "trunk_reference", "set_trunk_pitch", "planar_fk",
           "trunk_com_x"]

#: Default saturation of the trunk lean (rad), see :attr:`GaitParams.max_lean`.
DEFAULT_MAX_LEAN = 0.5


def trunk_com_height(params: BipedParams | None = None) -> float:
    """l_c: distance from the hip axis to the trunk CoM along the trunk (m)."""
    p = DEFAULT_PARAMS if params is None else params
    return p.trunk_com_fraction * p.trunk_length


def trunk_reference(x_trunk_com: np.ndarray | float, hip_x: np.ndarray | float,
                    params: BipedParams | None = None,
                    max_lean: float = DEFAULT_MAX_LEAN) -> np.ndarray:
    """Absolute trunk pitch (rad) that puts the trunk CoM at x = x_trunk_com.

    theta = asin((x_tc - x_hip) / l_c), l_c = trunk_com_fraction * trunk_length,
    saturated to [-max_lean, max_lean]. The saturation keeps the reference
    physical: a request farther than l_c from the hip has no solution at
    all, and large leans (trunk toward the thighs) are not walking; inside
    the band the inverse is exact. Broadcasts over its inputs (m).
    """
    p = DEFAULT_PARAMS if params is None else params
    if not 0 < max_lean < math.pi / 2:
        raise ParameterError(f"max_lean must lie in (0, pi/2), got {max_lean!r}")
    x_tc, x_h = np.asarray(x_trunk_com, dtype=float), np.asarray(hip_x, dtype=float)
    for name, v in (("x_trunk_com", x_tc), ("hip_x", x_h)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} contains NaN or inf")
    l_c = trunk_com_height(p)
    if l_c <= 0:
        raise ParameterError("params.trunk_com_fraction is 0: the trunk CoM is on the hip axis and "
                             "leaning cannot move it")
    # Clipping the sine to +/- sin(max_lean) equals clipping the angle (asin
    # is monotone) and never hands asin a value outside [-1, 1].
    limit = math.sin(max_lean)
    return np.arcsin(np.clip((x_tc - x_h) / l_c, -limit, limit))


def set_trunk_pitch(q: np.ndarray, theta: np.ndarray | float) -> np.ndarray:
    """Joint vector(s) with the trunk at absolute pitch theta and the legs unchanged.

    q (..., 6); theta broadcasts over the leading axes. With the current
    trunk pitch theta0 = q0 + q1 + q2 and delta = theta - theta0:
    q2 += delta (stance hip) and q3 -= delta (swing hip), so the swing thigh
    keeps its absolute pitch (for the plan, theta0 = 0 and q3 = q3_plan -
    theta) and every other absolute link pitch is unchanged: hip, swing
    ankle and swing foot stay on the plan, only the trunk leans. The map is
    affine with unit linear part, so it applies equally to rates (pass qd
    and theta_d) and accelerations (qdd and theta_dd).
    """
    q = np.array(q, dtype=float)  # a copy: the caller's array is left alone
    if q.shape[-1:] != (6,):
        raise ShapeError(f"q needs a last axis of 6, got {q.shape}")
    delta = np.asarray(theta, dtype=float) - q[..., :3].sum(axis=-1)
    q[..., 2] += delta
    q[..., 3] -= delta
    return q


def planar_fk(q: np.ndarray, params: BipedParams | None = None) -> dict[str, np.ndarray]:
    """Closed-form sagittal FK of the stance-rooted model (vectorized).

    q (..., 6). Returns (x, z) arrays (..., 2) in metres: ``hip``,
    ``swing_ankle``, ``trunk_com``; and ``trunk_pitch``, ``swing_foot_pitch``
    (...,) in rad. With a_i the absolute pitches: knee = (0, h) + L2 (sin a0,
    cos a0), hip = knee + L1 (sin a1, cos a1), trunk CoM = hip + l_c (sin a2,
    cos a2), swing ankle = hip + L1 u(a3) + L2 u(a4).
    """
    p = DEFAULT_PARAMS if params is None else params
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise ShapeError(f"q needs a last axis of 6, got {q.shape}")
    a = np.cumsum(q, axis=-1)  # absolute pitches of shank, thigh, trunk, thigh, shank, foot
    up = lambda phi: -_u(phi)  # noqa: E731 - a link pointing up has -u
    hip = (np.array([0.0, p.ankle_height]) + p.shank_length * up(a[..., 0])
           + p.thigh_length * up(a[..., 1]))
    return {
        "hip": hip,
        "trunk_com": hip + trunk_com_height(p) * up(a[..., 2]),
        "swing_ankle": hip + leg_fk(a[..., 3], a[..., 4], p.thigh_length, p.shank_length),
        "trunk_pitch": a[..., 2],
        "swing_foot_pitch": a[..., 5],
    }


def trunk_com_x(q: np.ndarray, params: BipedParams | None = None) -> np.ndarray:
    """Trunk-CoM x (m) of joint vector(s) q (..., 6), closed form (the inverse
    of :func:`trunk_reference` when the lean is not saturated)."""
    return planar_fk(q, params)["trunk_com"][..., 0]
