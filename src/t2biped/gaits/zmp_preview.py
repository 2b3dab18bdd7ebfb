r"""ZMP preview control on the cart-table model (Kajita et al. 2003): the discrete cart-table
system, the optimal preview gains (a discrete Riccati equation, scipy.linalg.solve_discrete_are)
and the tracking of a ZMP reference, p = c - (z_c / g) c'' (m).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg

__all__ = ["preview_gains", "preview_track", "cart_table_zmp"]


def _cart_table(dt: float, zc: float, g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([[dt ** 3 / 6], [dt * dt / 2], [dt]])
    C = np.array([[1.0, 0.0, -zc / g]])
    return A, B, C


@lru_cache(maxsize=16)
def preview_gains(dt: float, zc: float, g: float, qe: float, r: float, n_preview: int
                  ) -> tuple[float, np.ndarray, np.ndarray]:
    r"""(Gi, Gx, Gd) of the preview servo on the cart-table model.

    Augmented state :math:`\tilde x = [e, \Delta x]` with :math:`e = Cx -
    p_{ref}`: :math:`\tilde A = [[1, CA], [0, A]]`, :math:`\tilde B = [CB;
    B]`, :math:`\tilde Q = \mathrm{diag}(Q_e, 0, 0, 0)`; P from
    ``scipy.linalg.solve_discrete_are``. The law is

    .. math:: u(k) = -G_i \sum_{i \le k} e(i) - G_x x(k) - \sum_{j=1}^{N_L} G_d(j)\, p_{ref}(k + j).
    """
    A, B, C = _cart_table(dt, zc, g)
    At = np.block([[np.ones((1, 1)), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    Qt = np.diag([qe, 0.0, 0.0, 0.0])
    R = np.array([[r]])
    P = scipy.linalg.solve_discrete_are(At, Bt, Qt, R)
    S = R + Bt.T @ P @ Bt
    K = np.linalg.solve(S, Bt.T @ P @ At)
    gi, gx = float(K[0, 0]), K[0, 1:].copy()
    Ac = At - Bt @ K
    X = -Ac.T @ P @ np.array([[1.0], [0.0], [0.0], [0.0]])
    gd = np.empty(n_preview)
    for j in range(n_preview):
        gd[j] = float(np.linalg.solve(S, Bt.T @ X)[0, 0])
        X = Ac.T @ X
    return gi, gx, gd


def preview_track(p_ref: np.ndarray, dt: float, zc: float, g: float = 9.81, qe: float = 1.0, r: float = 1e-6,
                  preview_time: float = 1.6, x0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run the preview servo along ``p_ref`` (K,) on the grid ``dt``.

    Returns (state (K, 3) = [c, cd, cdd], zmp (K,) = the cart-table ZMP of
    each state). The reference is held at its last value beyond its end
    (the preview looks ``preview_time`` ahead). ``x0`` defaults to rest at
    p_ref[0].
    """
    p_ref = np.asarray(p_ref, dtype=float)
    n_prev = int(round(preview_time / dt))
    gi, gx, gd = preview_gains(float(dt), float(zc), float(g), float(qe), float(r), n_prev)
    A, B, C = _cart_table(dt, zc, g)
    K = p_ref.shape[0]
    padded = np.concatenate([p_ref, np.full(n_prev + 1, p_ref[-1])])
    x = np.array([p_ref[0], 0.0, 0.0]) if x0 is None else np.asarray(x0, dtype=float).copy()
    states = np.empty((K, 3))
    zmp = np.empty(K)
    err_sum = 0.0
    for k in range(K):
        states[k] = x
        p = float(C[0] @ x)
        zmp[k] = p
        err_sum += p - p_ref[k]
        u = -gi * err_sum - gx @ x - gd @ padded[k + 1:k + 1 + n_prev]
        x = A @ x + B[:, 0] * u
    return states, zmp


def cart_table_zmp(c: np.ndarray, cdd: np.ndarray, zc: float, g: float = 9.81) -> np.ndarray:
    """ZMP of the cart-table model, c - zc cdd / g (m)."""
    return np.asarray(c) - zc / g * np.asarray(cdd)


# --- the plan ------------------------------------------------------------------
