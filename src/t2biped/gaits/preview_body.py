"""The preview walk's body: joints from hip and ankles, the hip that puts the
multibody CoM on the cart, and the trunk lean's place in it
(:func:`t2biped.gaits.preview.plan_preview_walk`, steps 4 and 6)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin

from ..errors import ParameterError, ReachError
from ..robot.model import _total_com_unchecked, stance_model
from ..robot.params import BipedParams
from .paper_step import joints_from_links, leg_ik, leg_ik_derivatives

__all__ = ["hip_for_com"]


@lru_cache(maxsize=4)
def _stance(params: BipedParams) -> tuple[pin.Model, pin.Data]:

    model = stance_model(params)
    return model, model.createData()


def _joints(params: BipedParams, hip: np.ndarray, st_x: np.ndarray, sw: np.ndarray, theta,
            hip_d: np.ndarray | None = None, hip_dd: np.ndarray | None = None, sw_d: np.ndarray | None = None,
            sw_dd: np.ndarray | None = None, theta_d=0.0, theta_dd=0.0):
    L1, L2, h = params.thigh_length, params.shank_length, params.ankle_height
    ds = np.stack([st_x - hip[:, 0], h - hip[:, 1]], axis=1)
    dw = sw - hip
    st1, st2 = leg_ik(ds[:, 0], ds[:, 1], L1, L2, "stance ankle")
    sw1, sw2 = leg_ik(dw[:, 0], dw[:, 1], L1, L2, "swing ankle")
    q = joints_from_links(np.stack([st1, st2], 1), np.stack([sw1, sw2], 1), theta)
    if hip_d is None:
        return q
    std, stdd = leg_ik_derivatives(st1, st2, -hip_d, -hip_dd, L1, L2, "stance ankle")
    swd, swdd = leg_ik_derivatives(sw1, sw2, sw_d - hip_d, sw_dd - hip_dd, L1, L2, "swing ankle")
    qd = joints_from_links(std, swd, theta_d)
    qdd = joints_from_links(stdd, swdd, theta_dd)
    return q, qd, qdd


def _multibody_com(params: BipedParams, q: np.ndarray, st_x: np.ndarray) -> np.ndarray:
    # the fixed point calls this some 80,000 times a plan: the unchecked path (q comes from the
    # IK, finite and of the model's size; the model and data are this module's own)

    model, data = _stance(params)
    out = np.empty((q.shape[0], 2))
    for i, qi in enumerate(q):
        _, c = _total_com_unchecked(model, data, qi)
        out[i] = (c[0] + st_x[i], c[2])
    return out


def hip_for_com(params: BipedParams, com: np.ndarray, st_x: np.ndarray, sw: np.ndarray, theta,
                tol: float = 1e-10, iterations: int = 60) -> np.ndarray:
    """Hip (x, z) per row putting the multibody CoM at ``com`` (K, 2), by fixed point.

    ``st_x`` (K,): stance ankle x; ``sw`` (K, 2): swing ankle (x, z); trunk
    pitch theta (rad): a scalar or one per row (K,).
    """
    per_row = np.ndim(theta) > 0
    hip = com - np.array([0.0, 0.014])
    active = np.ones(com.shape[0], bool)
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        q = _joints(params, hip[idx], st_x[idx], sw[idx], theta[idx] if per_row else theta)
        err = com[idx] - _multibody_com(params, q, st_x[idx])
        hip[idx] += err
        active[idx[np.max(np.abs(err), axis=1) < tol]] = False
    if np.any(active):
        raise ParameterError(f"the CoM-to-hip fixed point did not converge at {int(active.sum())} grid points")
    return hip


def _segment_derivatives(x: np.ndarray, stance: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives of x on the grid (second-order
    differences), piecewise between support exchanges, where the stance label
    (hence the meaning of hip offsets) stays the same."""
    x_d, x_dd = np.zeros_like(x), np.zeros_like(x)
    cut = np.flatnonzero(np.diff(stance) != 0) + 1
    for seg in np.split(np.arange(x.shape[0]), cut):
        if seg.size >= 3:
            x_d[seg] = np.gradient(x[seg], dt, axis=0, edge_order=2)
            x_dd[seg] = np.gradient(x_d[seg], dt, axis=0, edge_order=2)
    return x_d, x_dd


def _hip_and_lean(g, p: BipedParams, tl: dict, com: np.ndarray, lean):
    """(hip (K, 2) holding the multibody CoM on the cart, trunk pitch, upright hip (K, 2)).

    The pitch is ``g.trunk_pitch`` (lean None), or lean(frames of the
    upright plan): the lean is read from the hip the upright trunk needs, not
    from the hip it moves. Read from the moved hip, theta = lean(hip(theta))
    is an algebraic loop of gain (1 - f') m_trunk / m_moved (f' the FLC's
    slope in the hip input), above 1 where the FLC is steep: it has several
    roots there, and the root followed jumps (measured with the paper preset:
    the lean swinging 28 deg within two samples of double support).
    """
    upright = hip_for_com(p, com, tl["stance_x"], tl["swing"], g.trunk_pitch, g.com_tolerance, g.com_iterations)
    if lean is None:
        return upright, g.trunk_pitch, upright
    frames = {"hip": upright, "stance_x": tl["stance_x"], "swing": tl["swing"], "blend": tl["blend"]}
    theta = np.asarray(lean(frames), dtype=float)
    if theta.shape != (com.shape[0],) or not np.all(np.isfinite(theta)):
        raise ParameterError(f"the trunk lean must give {com.shape[0]} finite pitches (rad)")
    try:
        hip = hip_for_com(p, com, tl["stance_x"], tl["swing"], theta, g.com_tolerance, g.com_iterations)
    except ValueError as exc:  # leg_ik: the lean's CoM correction moved the hip out of a leg's reach
        raise ReachError(f"the trunk lean ({np.degrees(theta.min()):+.1f} .. {np.degrees(theta.max()):+.1f} "
                             f"deg) needs a hip out of the legs' reach: {exc}") from None
    return hip, theta, upright
