r"""Scaled unscented transform: van der Merwe's sigma points and weights.

For a state of dimension :math:`L` with mean :math:`\hat x` and a square
root :math:`S` of its covariance (:math:`P = S S^T`), the scaled unscented
transform (Julier 2002; van der Merwe and Wan 2001, eq. 4-5) uses
:math:`2L + 1` sigma points

.. math::
    \lambda = \alpha^2 (L + \kappa) - L, \qquad \gamma = \sqrt{L + \lambda}

    \mathcal X_0 = \hat x, \quad
    \mathcal X_i = \hat x + \gamma S_{:,i}, \quad
    \mathcal X_{L+i} = \hat x - \gamma S_{:,i} \quad (i = 1..L)

    W_0^{(m)} = \frac{\lambda}{L + \lambda}, \quad
    W_0^{(c)} = W_0^{(m)} + (1 - \alpha^2 + \beta), \quad
    W_i^{(m)} = W_i^{(c)} = \frac{1}{2 (L + \lambda)} .

The paper (Section 3B) uses alpha = 1, beta = 2, kappa = 0: lambda = 0,
gamma = sqrt(L), W0m = 0, W0c = 2, Wi = 1/(2L). A small alpha (1e-3, van der
Merwe's usual choice) makes :math:`W_0^{(c)}` large and negative, which is
why the square-root filter needs a Cholesky *downdate*.

Sigma points are stored as rows: an array of shape (2L + 1, L), the batch
layout the process and measurement models take.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ParameterError

__all__ = ["MerweWeights", "merwe_weights", "sigma_offsets", "sigma_points", "unscented_mean", "ut_mean",
           "deviations"]


@dataclass(frozen=True)
class MerweWeights:
    """Weights and spread of the scaled unscented transform (see module doc)."""

    n: int
    """State dimension L."""
    alpha: float
    beta: float
    kappa: float
    lam: float
    """lambda = alpha^2 (L + kappa) - L."""
    gamma: float
    """Spread sqrt(L + lambda) multiplying the columns of S."""
    Wm: np.ndarray
    """Mean weights, shape (2L + 1,)."""
    Wc: np.ndarray
    """Covariance weights, shape (2L + 1,)."""

    @property
    def Wc0(self) -> float:
        """Central covariance weight W0c (may be negative)."""
        return float(self.Wc[0])

    @property
    def Wi(self) -> float:
        """Common weight W_i = 1 / (2 (L + lambda)) of the 2L outer points (> 0)."""
        return float(self.Wc[1])


def merwe_weights(n: int, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0) -> MerweWeights:
    """Scaled-UT weights for dimension ``n``; raises ParameterError on bad values.

    Requires ``n >= 1``, ``alpha > 0`` and ``n + kappa > 0`` (so that
    ``L + lambda = alpha^2 (n + kappa) > 0`` and the outer weights are
    positive, which the square-root filter's QR step needs).
    """
    if int(n) != n or n < 1:
        raise ParameterError(f"state dimension must be a positive integer, got {n!r}")
    n = int(n)
    for name, val in (("alpha", alpha), ("beta", beta), ("kappa", kappa)):
        if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val):
            raise ParameterError(f"{name} must be a finite real number, got {val!r}")
    if not alpha > 0:
        raise ParameterError(f"alpha must be > 0, got {alpha}")
    if not n + kappa > 0:
        raise ParameterError(f"n + kappa must be > 0 (n = {n}), got kappa = {kappa}")
    c = alpha**2 * (n + kappa)  # = n + lambda > 0
    lam = c - n
    Wm = np.full(2 * n + 1, 0.5 / c)
    Wc = Wm.copy()
    Wm[0] = lam / c
    Wc[0] = lam / c + (1.0 - alpha**2 + beta)
    Wm.setflags(write=False)
    Wc.setflags(write=False)
    return MerweWeights(n=n, alpha=float(alpha), beta=float(beta), kappa=float(kappa),
                        lam=float(lam), gamma=math.sqrt(c), Wm=Wm, Wc=Wc)


@lru_cache(maxsize=32)
def sigma_offsets(n: int, gamma: float) -> np.ndarray:
    """Read-only (2n + 1, n) matrix E = gamma [0; I; -I]: sigma points are x + E S^T.

    The product is exact (each entry is gamma * S[j, i] plus exact zeros),
    and one matrix product replaces a Python-level assembly of 2n + 1 rows.
    """
    E = np.zeros((2 * n + 1, n))
    idx = np.arange(n)
    E[1 + idx, idx] = gamma
    E[1 + n + idx, idx] = -gamma
    E.setflags(write=False)
    return E


def sigma_points(x: np.ndarray, S: np.ndarray, gamma: float) -> np.ndarray:
    """Rows ``[x, x + gamma S[:, i], x - gamma S[:, i]]``, shape (2n + 1, n).

    ``S`` is any square root of the covariance (P = S S^T).
    """
    return sigma_offsets(x.shape[0], gamma) @ S.T + x


def unscented_mean(Y: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    r"""Weighted mean :math:`\sum_i W_i^{(m)} \mathcal Y_i` of rows ``Y`` (2n + 1, m).

    With non-negative weights (alpha >= sqrt(n / (n + kappa)), e.g. the
    paper's alpha = 1) this is the plain weighted sum. With a negative
    :math:`W_0^{(m)}` (small alpha: the weights are about +-1/alpha^2) the
    plain sum would cancel catastrophically (~1e-10 |y| at alpha = 1e-3), so
    it is computed as :math:`\mathcal Y_0 + \sum_{i \ge 1} W_i^{(m)} (\mathcal Y_i - \mathcal Y_0)`
    (equal, since the weights sum to 1), whose terms are small deviations.
    """
    if Wm[0] >= 0.0:
        return Wm @ Y
    Y0 = Y[0]
    return Y0 + Wm[1:] @ (Y[1:] - Y0)


def ut_mean(Y: np.ndarray, Wm: np.ndarray, mean_fn=None) -> np.ndarray:
    """Unscented mean of rows ``Y``: :func:`unscented_mean`, or a user's ``mean_fn(Y, Wm)``
    (filterpy's ``x_mean_fn`` / ``z_mean_fn``, e.g. a circular mean for angles)."""
    if mean_fn is None:
        return unscented_mean(Y, Wm)
    m = np.asarray(mean_fn(Y, Wm), dtype=float)
    if m.shape != Y.shape[1:]:
        raise ValueError(f"mean function returned shape {m.shape}, expected {Y.shape[1:]}")
    return m


def deviations(Y: np.ndarray, mean: np.ndarray, residual=None) -> np.ndarray:
    """Rows ``Y_i - mean``, or a user's batched ``residual(Y, mean)`` (filterpy's
    ``residual_x`` / ``residual_z``, e.g. an angle difference wrapped to [-pi, pi))."""
    if residual is None:
        return Y - mean
    D = np.asarray(residual(Y, mean), dtype=float)
    if D.shape != Y.shape:
        raise ValueError(f"residual function returned shape {D.shape}, expected {Y.shape}")
    return D
