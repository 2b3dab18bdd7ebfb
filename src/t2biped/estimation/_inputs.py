"""The filters' input checks and conversions: states, covariances (any positive semi-definite
one, with its root), square roots, read-only views, and per-state wrappers of f and h.
:mod:`t2biped.estimation.base` re-exports them.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..errors import ParameterError, ShapeError
from ._linalg import chol_lower, qr_upper

__all__ = ["as_state", "as_covariance", "as_sqrt", "psd_sqrt", "psd_tolerance", "per_state", "per_state_pair"]

_SYM_RTOL = 1e-10


def as_state(x: Any, name: str = "x0", n: int | None = None) -> np.ndarray:
    """A finite 1-D float vector (copy); ShapeError/ParameterError otherwise."""
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a vector of numbers: {exc}") from exc
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.shape != (n,)):
        want = f"({n},)" if n is not None else "(n,) with n >= 1"
        raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ParameterError(f"{name} contains NaN or inf")
    return arr


#: PSD tolerance factor: an eigenvalue above ``-_PSD_RTOL * n * eps * |M|_2`` is rounding.
_PSD_RTOL = 10.0


def psd_tolerance(lam: np.ndarray) -> float:
    r"""Rounding tolerance of the eigenvalues ``lam`` of a symmetric n x n matrix M.

    A PSD matrix assembled in floating point (e.g. ``G G^T var`` as in
    ``filterpy.common.Q_discrete_white_noise``) carries entry errors of a few
    eps |M|, and a backward-stable eigensolver adds O(n eps |M|_2) (Golub
    and Van Loan, sec. 8.1): an eigenvalue of magnitude below
    :math:`\tau = 10\, n\, \epsilon\, \|M\|_2` is zero to working precision.
    """
    return _PSD_RTOL * lam.shape[0] * np.finfo(float).eps * float(np.abs(lam).max(initial=0.0))


def psd_sqrt(M: np.ndarray, name: str = "M") -> np.ndarray:
    r"""Lower-triangular root ``L`` of a symmetric positive *semi*-definite ``M`` (L L^T = M).

    Without jitter: :math:`M = V \Lambda V^T` (``eigh``), eigenvalues in
    :math:`[-\tau, \tau]` (:func:`psd_tolerance`) set to zero (the directions
    with no uncertainty are dropped), then :math:`B = V \Lambda^{1/2}` is made
    lower-triangular by one QR of :math:`B^T` (:math:`B B^T = R^T R`, so
    ``L = R^T`` up to column signs, normalized to a non-negative diagonal).
    The zero directions show as zeros on the diagonal of ``L``. An eigenvalue
    below :math:`-\tau` raises :class:`ParameterError` naming it.
    """
    lam, V = np.linalg.eigh(M)
    tol = psd_tolerance(lam)
    if lam.min() < -tol:
        raise ParameterError(f"{name} is not positive semi-definite (smallest eigenvalue {lam.min():.3g}, "
                             f"below the rounding tolerance -{tol:.3g} = -10 n eps |{name}|)")
    B = V * np.sqrt(np.where(lam > tol, lam, 0.0))
    R = qr_upper(np.ascontiguousarray(B.T))
    L = R.T
    return np.ascontiguousarray(L * np.where(np.diagonal(L) < 0.0, -1.0, 1.0))


def as_covariance(M: Any, n: int | None, name: str, *,
                  definite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Validate a covariance matrix; return (symmetrized copy, lower square root).

    Requires shape (n, n) (any n >= 1 if ``n`` is None; a scalar ``s`` means
    ``s I``, 1 x 1 when ``n`` is None), finite entries, symmetry to a
    relative 1e-10, and positive semi-definiteness to rounding
    (:func:`psd_sqrt`); with ``definite=True``, positive definiteness (the
    Cholesky factorization must succeed). The root is the Cholesky factor
    whenever that succeeds (the positive-definite path is unchanged), else
    :func:`psd_sqrt`'s.
    """
    try:
        arr = np.array(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a matrix of numbers: {exc}") from exc
    if arr.ndim == 0:
        arr = arr * np.eye(1 if n is None else n)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0 or (
            n is not None and arr.shape != (n, n)):
        want = f"({n}, {n})" if n is not None else "(m, m) with m >= 1"
        raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ParameterError(f"{name} contains NaN or inf")
    scale = float(np.abs(arr).max())
    asym = float(np.abs(arr - arr.T).max())
    if asym > _SYM_RTOL * max(scale, 1e-300):
        raise ParameterError(f"{name} is not symmetric (max |{name} - {name}^T| = {asym:.3g})")
    arr = 0.5 * (arr + arr.T)
    L, info = chol_lower(arr)
    if info != 0 or not np.diagonal(L).min() > 0.0:
        if definite:
            lam = float(np.linalg.eigvalsh(arr).min())
            raise ParameterError(f"{name} is not positive definite (smallest eigenvalue {lam:.3g})")
        L = psd_sqrt(arr, name)
    return arr, np.ascontiguousarray(L)


def as_sqrt(S: Any, n: int, name: str = "S0") -> np.ndarray:
    """Validate a covariance square root (P = S S^T); return it lower-triangular.

    A square ``S`` that is not lower-triangular is re-triangularized by a
    QR factorization of ``S^T`` (``S S^T = R^T R``). A singular ``S``
    (a positive semi-definite P) is accepted.
    """
    try:
        arr = np.array(S, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a matrix of numbers: {exc}") from exc
    if arr.shape != (n, n):
        raise ShapeError(f"{name} must have shape ({n}, {n}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ParameterError(f"{name} contains NaN or inf")
    if np.any(np.triu(arr, 1)):
        arr = np.ascontiguousarray(qr_upper(arr.T).T)
    return np.ascontiguousarray(arr)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def per_state(fn: Callable[..., Any]) -> Callable[..., np.ndarray]:
    """Batch a per-state function: ``fn(x, *args)`` on each row of ``X``, stacked (N, k).

    What ``vectorize=False`` does to filterpy-style ``fx(x, dt)``, ``hx(x)``
    and residual hooks (a scalar result is a 1-vector). One Python call per
    row: convenient, not fast -- write batched models where speed matters.
    """
    def batched(X: np.ndarray, *args: Any, **kwargs: Any) -> np.ndarray:
        rows = [np.ravel(np.asarray(fn(x, *args, **kwargs), dtype=float)) for x in X]
        return np.array(rows, dtype=float).reshape(X.shape[0], -1)

    batched.__wrapped__ = fn  # type: ignore[attr-defined]
    return batched


def per_state_pair(fn: Callable[..., Any]) -> Callable[..., np.ndarray]:
    """Batch a per-state ``fn(x, dx)`` (filterpy's ``state_add``) over paired rows of X and dX."""
    def batched(X: np.ndarray, D: np.ndarray) -> np.ndarray:
        rows = [np.ravel(np.asarray(fn(x, d), dtype=float)) for x, d in zip(X, D)]
        return np.array(rows, dtype=float).reshape(X.shape[0], -1)

    batched.__wrapped__ = fn  # type: ignore[attr-defined]
    return batched


#: ``residual(A, b) -> A - b``: batched residual hook, rows of A (N, d) against b (d,).
Residual = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ``mean_fn(Y, Wm) -> (d,)``: weighted mean of the rows of Y (N, d).
MeanFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
