"""Two-link leg kinematics in the sagittal plane: FK, closed-form IK with the knee forward, and
its analytic rates and accelerations; and the stance-rooted model's joints from absolute link pitches.

The formulas (the paper's step and the preview walk use them)
------------------------------------------------------------
Describe a leg hanging from the hip by the absolute pitches phi1 of its
thigh and phi2 of its shank, with u(phi) = (-sin phi, -cos phi) the unit
vector a link of pitch phi points along, hip to distal end:

    ankle - hip = L1 u(phi1) + L2 u(phi2),   knee flexion kappa = phi2 - phi1 >= 0.

For d = ankle - hip with r = |d|:  cos kappa = (r^2 - L1^2 - L2^2) / (2 L1 L2),
psi = atan2(-d_x, -d_z) (pitch of the hip-to-ankle line),
alpha = atan2(L2 sin kappa, L1 + L2 cos kappa),  phi1 = psi - alpha,
phi2 = phi1 + kappa. The minus sign on alpha puts the knee ahead of the
hip-ankle line (human-like). With trunk pitch theta, the joints of the
stance-rooted model are (reversed stance chain: its shank pitch is q0, its
thigh pitch q0 + q1, the trunk's q0 + q1 + q2):

    q0 = phi2_st, q1 = phi1_st - phi2_st (< 0), q2 = theta - phi1_st,
    q3 = phi1_sw - theta, q4 = phi2_sw - phi1_sw (> 0), q5 = -phi2_sw.

Rates and accelerations are analytic, not finite differences: with
J = [L1 u'(phi1), L2 u'(phi2)], u'(phi) = (-cos phi, sin phi), u'' = -u,

    phid = J^-1 dd,   phidd = J^-1 (ddd + L1 u(phi1) phid1^2 + L2 u(phi2) phid2^2),

and det J = -L1 L2 sin kappa, so the knee must stay bent.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError

__all__ = ["leg_fk", "leg_ik", "leg_ik_derivatives", "joints_from_links"]


# --- two-link inverse kinematics -------------------------------------------

def _u(phi: np.ndarray) -> np.ndarray:
    """Unit vector (x, z) along a hanging link of absolute pitch phi; shape (..., 2)."""
    return np.stack([-np.sin(phi), -np.cos(phi)], axis=-1)


def _du(phi: np.ndarray) -> np.ndarray:
    """d u / d phi = (-cos phi, sin phi); shape (..., 2)."""
    return np.stack([-np.cos(phi), np.sin(phi)], axis=-1)


def leg_fk(phi1: np.ndarray, phi2: np.ndarray, L1: float, L2: float) -> np.ndarray:
    """Ankle minus hip (x, z) in metres of a leg with absolute link pitches
    phi1 (thigh) and phi2 (shank): L1 u(phi1) + L2 u(phi2); shape (..., 2)."""
    return L1 * _u(np.asarray(phi1, dtype=float)) + L2 * _u(np.asarray(phi2, dtype=float))


def leg_ik(dx: np.ndarray | float, dz: np.ndarray | float, L1: float, L2: float,
           what: str = "target") -> tuple[np.ndarray, np.ndarray]:
    """Absolute thigh and shank pitches (rad) putting the ankle at hip + (dx, dz), knee forward.

    Vectorized over broadcastable ``dx``, ``dz`` (m). Returns (phi1, phi2)
    with knee flexion phi2 - phi1 in [0, pi] (see the module docstring).
    Raises ValueError naming the first point that lies outside the annulus
    |L1 - L2| <= r <= L1 + L2 (``what`` says whose point it is).
    """
    if not (L1 > 0 and L2 > 0):
        raise ValueError(f"link lengths must be > 0, got L1={L1!r}, L2={L2!r}")
    dx, dz = np.broadcast_arrays(np.asarray(dx, dtype=float), np.asarray(dz, dtype=float))
    if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dz))):
        raise ValueError(f"{what}: dx, dz contain NaN or inf")
    r2 = dx * dx + dz * dz
    r = np.sqrt(r2)
    # A few ulps of slack so that a point computed at full stretch by FK is
    # still accepted; beyond that the leg cannot reach.
    slack = 1e-12 * (L1 + L2)
    bad = (r > L1 + L2 + slack) | (r < abs(L1 - L2) - slack)
    if np.any(bad):
        i = np.unravel_index(int(np.flatnonzero(bad.ravel())[0]), bad.shape) if bad.ndim else ()
        where = f" at index {tuple(int(k) for k in i)}" if bad.ndim else ""
        raise ValueError(
            f"{what}{where}: point (dx={float(dx[i]):.6g}, dz={float(dz[i]):.6g}) m is out of reach "
            f"of a {L1:g} + {L2:g} m leg: distance {float(r[i]):.6g} m not in "
            f"[{abs(L1 - L2):.6g}, {L1 + L2:.6g}]")
    cos_k = np.clip((r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2), -1.0, 1.0)
    kappa = np.arccos(cos_k)
    psi = np.arctan2(-dx, -dz)
    alpha = np.arctan2(L2 * np.sin(kappa), L1 + L2 * cos_k)
    phi1 = psi - alpha  # minus: knee ahead of the hip-ankle line
    return phi1, phi1 + kappa


def leg_ik_derivatives(phi1: np.ndarray, phi2: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                       L1: float, L2: float, what: str = "target",
                       min_sin_knee: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Link-pitch rates and accelerations from the ankle's velocity and
    acceleration relative to the hip.

    ``phi1``, ``phi2``: shape (...); ``vel``, ``acc``: (..., 2) in m/s and
    m/s^2. Returns (phid, phidd), each (..., 2) = [thigh, shank] in rad/s,
    rad/s^2: phid = J^-1 v and phidd = J^-1 (a + L1 u1 phid1^2 + L2 u2 phid2^2)
    with J = [L1 u'(phi1), L2 u'(phi2)]. Raises ValueError near the
    straight-knee singularity (|sin kappa| < min_sin_knee), where J^-1 blows up.
    """
    phi1, phi2 = np.asarray(phi1, dtype=float), np.asarray(phi2, dtype=float)
    vel, acc = np.asarray(vel, dtype=float), np.asarray(acc, dtype=float)
    if vel.shape[-1:] != (2,) or acc.shape[-1:] != (2,):
        raise ShapeError(f"vel and acc need a last axis of 2 (x, z), got {vel.shape} and {acc.shape}")
    c1, c2 = _du(phi1), _du(phi2)
    a11, a21 = L1 * c1[..., 0], L1 * c1[..., 1]
    a12, a22 = L2 * c2[..., 0], L2 * c2[..., 1]
    det = a11 * a22 - a12 * a21  # = L1 L2 sin(phi1 - phi2) = -L1 L2 sin(kappa)
    if np.any(np.abs(det) < min_sin_knee * L1 * L2):
        raise ValueError(f"{what}: knee (nearly) straight, the leg Jacobian is singular")

    def solve(b: np.ndarray) -> np.ndarray:
        # 2x2 inverse in closed form, vectorized over the leading axes.
        return np.stack([(a22 * b[..., 0] - a12 * b[..., 1]) / det,
                         (-a21 * b[..., 0] + a11 * b[..., 1]) / det], axis=-1)

    phid = solve(vel)
    centripetal = (L1 * _u(phi1) * phid[..., 0:1] ** 2 + L2 * _u(phi2) * phid[..., 1:2] ** 2)
    return phid, solve(acc + centripetal)


def joints_from_links(stance: np.ndarray, swing: np.ndarray, trunk: np.ndarray | float) -> np.ndarray:
    """Joint vector(s) q (..., 6) of the stance-rooted model from absolute pitches.

    ``stance`` and ``swing``: (..., 2) = [thigh, shank] pitches in the
    hanging-leg convention; ``trunk``: trunk pitch. The map is linear, so it
    turns rates into rates and accelerations into accelerations as well.
    The swing foot is kept at pitch 0 (flat).
    """
    stance, swing = np.asarray(stance, dtype=float), np.asarray(swing, dtype=float)
    trunk = np.broadcast_to(np.asarray(trunk, dtype=float), stance.shape[:-1])
    return np.stack([
        stance[..., 1],                    # q0: stance shank pitch
        stance[..., 0] - stance[..., 1],   # q1: stance knee (< 0 when bent)
        trunk - stance[..., 0],            # q2: stance hip
        swing[..., 0] - trunk,             # q3: swing hip
        swing[..., 1] - swing[..., 0],     # q4: swing knee (> 0 when bent)
        -swing[..., 1],                    # q5: swing ankle, foot flat
    ], axis=-1)
