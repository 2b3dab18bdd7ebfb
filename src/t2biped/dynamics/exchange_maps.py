"""An estimate carried across the support exchange: its mean through the exchange map, its
covariance or covariance root through the map's Jacobian (:func:`t2biped.dynamics.exchange.exchange_jacobian`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import ShapeError
from .exchange import Support, _check_support, _states, impact_map
from ..robot.params import BipedParams

__all__ = ["map_mean", "map_covariance", "map_sqrt"]


def map_mean(x: np.ndarray, params: BipedParams | None = None, support: Support = "single") -> np.ndarray:
    """The exchange map x+ = Pi [q-, qd+] of a state (12,) or a batch (..., 12)
    (sigma points, particles: one Pinocchio call per state). With "auto"
    each state picks its own branch; an estimator wanting one branch for
    all should pass the one impact_map picks at its mean."""
    _check_support(support)
    x = _states(x)
    flat = x.reshape(-1, 12)
    out = np.array([impact_map(row, params, support).x_post for row in flat])
    return out.reshape(x.shape)


def _jacobian(J: np.ndarray) -> np.ndarray:
    J = np.asarray(J, dtype=float)
    if J.shape != (12, 12):
        raise ShapeError(f"the exchange Jacobian must be 12 x 12, got {J.shape}")
    return J


def map_covariance(P: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """J P J^T (12 x 12), symmetrized; ``jacobian`` from :func:`~t2biped.dynamics.exchange.exchange_jacobian`
    at the pre-exchange mean."""
    J = _jacobian(jacobian)
    P = np.asarray(P, dtype=float)
    if P.shape != (12, 12):
        raise ShapeError(f"P must be 12 x 12, got {P.shape}")
    out = J @ P @ J.T
    return 0.5 * (out + out.T)


def map_sqrt(S: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """Lower-triangular S' (12 x 12, diag >= 0) with S' S'^T = J S S^T J^T.

    S is any square root of P (12 x m, m >= 1; a lower Cholesky factor for
    the SRUKF). With (J S)^T = Q R (scipy QR, mode 'r'), (J S)(J S)^T =
    R^T R, so S' = R^T, its rows sign-flipped where R's diagonal is
    negative (D R with D = diag(+/-1) keeps R^T D D R = R^T R). When m < 12
    the missing rows of R are zero (S' is then singular, as J S S^T J^T is).
    """
    J = _jacobian(jacobian)
    S = np.asarray(S, dtype=float)
    if S.ndim != 2 or S.shape[0] != 12 or S.shape[1] < 1:
        raise ShapeError(f"S must be 12 x m with m >= 1, got {S.shape}")
    (R,) = scipy.linalg.qr((J @ S).T, mode="r")
    R12 = np.zeros((12, 12))
    R12[:min(12, R.shape[0])] = R[:12]
    signs = np.where(np.diag(R12) < 0, -1.0, 1.0)
    return (signs[:, None] * R12).T
