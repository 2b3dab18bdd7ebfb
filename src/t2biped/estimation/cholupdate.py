r"""Rank-k Cholesky update and downdate (the ``cholupdate`` SciPy lacks).

Given a lower-triangular ``L`` (n, n) with :math:`P = L L^T`, vectors
``X`` (n, k) and a real weight :math:`w` of either sign, return the
lower-triangular :math:`L'` with

.. math::  L' L'^T = L L^T + w X X^T .

Method (the "core matrix" form of Gill, Golub, Murray and Saunders, 1974,
*Methods for modifying matrix factorizations*, Math. Comp. 28, section 3)::

    L L^T + w X X^T = L (I + w V V^T) L^T ,   V = L^{-1} X   (triangular solve)
    I + w V V^T     = G G^T                    (Cholesky of the n x n core: I + rank k)
    L'              = L G                      (product of lower triangles)

``G`` is lower triangular, so ``L G`` is lower triangular and is the
Cholesky factor of the modified matrix (up to the signs of ``L``'s
diagonal, which it keeps). The whole modification is four BLAS/LAPACK
calls, vectorized over the n rows and the k vectors: there is no Python
loop over columns or vectors. For ``k = 1`` it is the modification of
MATLAB's ``cholupdate(R, x, '+'/'-')`` (``w = +-1``; MATLAB works on the
upper factor R = L^T); for ``k > 1`` it equals k successive rank-1
modifications (in any order), in one pass. Cost: one triangular solve,
one product V V^T, one core Cholesky and one triangular product,
O(n^2 k + n^3) flops. At the filters' sizes the calls' Python overhead
(~1 us each) dominates the flops, so four calls beat a LINPACK-style
sweep of rotations, which needs O(n k) Python-level steps.

Positive definiteness. An update (w > 0) always succeeds. A downdate
(w < 0) keeps ``P'`` positive definite iff all eigenvalues of the core
:math:`I + w V V^T` (that is :math:`1 + w \sigma_i(V)^2`) are positive; the
Cholesky of the core detects this exactly: if a pivot is not positive, or
its square is below ``rtol`` (default ``10 n eps``: the downdated matrix
is singular to working precision), :class:`CholeskyUpdateError` is raised
and nothing is returned. :func:`cholupdate_or_refactor` catches it and
re-factors the full covariance (:func:`nearest_pd_cholesky`), reporting
that it did, so callers can count recoveries. NaN or inf anywhere is
never "recovered": it raises.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError, T2BipedError
from ._linalg import _dpotrf, chol_lower, identity, solve_lower

__all__ = ["CholeskyUpdateError", "cholupdate", "cholupdate_or_refactor", "nearest_pd_cholesky"]

_EPS = float(np.finfo(float).eps)


class CholeskyUpdateError(T2BipedError, np.linalg.LinAlgError):
    """A Cholesky downdate would lose positive definiteness (or met NaN/inf).

    Derives from :class:`numpy.linalg.LinAlgError`, itself a ``ValueError``.
    """


def _core_factor(L: np.ndarray, X: np.ndarray, weight: float, rtol: float | None,
                 V: np.ndarray | None = None) -> np.ndarray:
    """L' = L chol(I + w V V^T), V = L^-1 X (or given); raises CholeskyUpdateError. No input checks."""
    n = L.shape[0]
    if V is None:
        V = solve_lower(L, X)
    VVt = np.multiply.outer(V, V) if V.ndim == 1 else V @ V.T
    if weight == -1.0:
        core = identity(n) - VVt            # the common downdate: one op fewer
    else:
        VVt *= weight
        core = VVt
        core += identity(n)
    G, info = _dpotrf(core, lower=1, clean=1)
    if info != 0:
        if not np.isfinite(core).all():
            raise CholeskyUpdateError("cholupdate: non-finite values (NaN or inf) in L or X")
        raise CholeskyUpdateError(
            f"cholupdate: the downdate (weight {weight:g}) loses positive definiteness "
            f"(pivot {info} of the core matrix I + w V V^T is not positive)")
    if weight < 0.0:
        # An update has core >= I (pivots >= 1); only a downdate can approach singularity.
        smallest = float(G.diagonal().min()) ** 2
        tol = 10.0 * n * _EPS if rtol is None else rtol
        if not smallest > tol:  # also catches NaN
            if not np.isfinite(core).all():
                raise CholeskyUpdateError("cholupdate: non-finite values (NaN or inf) in L or X")
            raise CholeskyUpdateError(
                f"cholupdate: the downdate (weight {weight:g}) leaves a matrix singular to working "
                f"precision (smallest core pivot^2 {smallest:.3g} <= rtol {tol:.3g})")
    return L @ G


def _check(L: np.ndarray, X: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray, float]:
    L = np.asarray(L, dtype=float)
    X = np.asarray(X, dtype=float)
    if L.ndim != 2 or L.shape[0] != L.shape[1]:
        raise ShapeError(f"cholupdate: L must be square (n, n), got shape {L.shape}")
    n = L.shape[0]
    if X.ndim not in (1, 2) or X.shape[0] != n:
        raise ShapeError(f"cholupdate: X must have shape ({n},) or ({n}, k), got {X.shape}")
    if not np.isfinite(L).all() or not np.isfinite(X).all():
        raise CholeskyUpdateError("cholupdate: L or X contains NaN or inf")
    weight = float(weight)
    if not np.isfinite(weight):
        raise ValueError(f"cholupdate: weight must be finite, got {weight}")
    if np.any(np.triu(L, 1)):
        raise ShapeError("cholupdate: L must be lower triangular (nonzero entries above the diagonal)")
    if not np.all(np.diagonal(L)):
        raise CholeskyUpdateError("cholupdate: L is singular (zero on its diagonal)")
    return L, X, weight


def cholupdate(L: np.ndarray, X: np.ndarray, weight: float = 1.0, *, rtol: float | None = None,
               check: bool = True) -> np.ndarray:
    r"""Lower-triangular ``L'`` with ``L' L'^T = L L^T + weight * X X^T``.

    Parameters
    ----------
    L : (n, n) array
        Nonsingular lower-triangular factor, :math:`P = L L^T`.
    X : (n,) or (n, k) array
        Update vector(s); each column is one rank-1 modification.
    weight : float
        Scale of the modification, either sign (``+1`` update, ``-1``
        downdate, or an unscented-transform weight such as :math:`W_0^{(c)}`).
    rtol : float, optional
        A downdate whose smallest squared core pivot is ``<= rtol`` is
        rejected as losing positive definiteness. Default ``10 n eps``.
    check : bool
        Validate shapes, finiteness and triangularity (the filters pass
        ``False`` on their hot path, having validated once).

    Returns
    -------
    (n, n) array
        New lower-triangular factor; keeps the sign of each diagonal entry
        of ``L`` (so it is *the* Cholesky factor if ``L`` was).

    Raises
    ------
    CholeskyUpdateError
        If the downdated matrix is not positive definite to working
        precision, or NaN/inf is met. ``L`` is never modified.
    """
    if check:
        L, X, weight = _check(L, X, weight)
    if weight == 0.0:
        return L.copy()
    return _core_factor(L, X, weight, rtol)


def nearest_pd_cholesky(P: np.ndarray, floor_rtol: float | None = None) -> np.ndarray:
    """Cholesky factor of ``P`` after projecting it onto the positive-definite cone.

    ``P`` is symmetrized, then factored; if that fails its eigenvalues are
    clipped below at ``floor_rtol * max(|lambda|)`` (default ``n eps * 10``)
    and it is rebuilt from the eigendecomposition (the nearest symmetric
    matrix in the Frobenius norm with that floor; Higham 1988). Raises
    :class:`CholeskyUpdateError` on NaN/inf or an all-zero ``P``.
    """
    P = np.asarray(P, dtype=float)
    if not np.isfinite(P).all():
        raise CholeskyUpdateError("covariance contains NaN or inf; cannot re-factor")
    n = P.shape[0]
    Ps = 0.5 * (P + P.T)
    c, info = chol_lower(Ps)
    if info == 0 and np.diagonal(c).min() > 0.0:
        return c
    lam, vec = np.linalg.eigh(Ps)
    scale = float(np.abs(lam).max())
    if not scale > 0.0:
        raise CholeskyUpdateError("covariance is zero; cannot re-factor")
    floor = (10.0 * n * _EPS if floor_rtol is None else floor_rtol) * scale
    lam = np.maximum(lam, floor)
    Pc = (vec * lam) @ vec.T
    c, info = chol_lower(0.5 * (Pc + Pc.T))
    if info != 0:  # pragma: no cover - a clipped spectrum always factors
        c, info = chol_lower(Pc + floor * np.eye(n))
        if info != 0:
            raise CholeskyUpdateError("covariance could not be re-factored")
    return c


def cholupdate_or_refactor(L: np.ndarray, X: np.ndarray, weight: float, *,
                           rtol: float | None = None, V: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """:func:`cholupdate` without input checks; on a failed downdate, re-factor.

    Returns ``(L', recovered)``. When the core-matrix downdate is rejected,
    the full matrix ``L L^T + weight X X^T`` is formed and factored by
    :func:`nearest_pd_cholesky` and ``recovered`` is ``True`` (the caller
    counts it). NaN/inf still raises :class:`CholeskyUpdateError`.
    ``V = L^-1 X`` may be passed when the caller already has it (it saves
    the triangular solve; the SRUKF gets it for free, see srukf.py).
    """
    if weight == 0.0:
        return L, False
    try:
        return _core_factor(L, X, weight, rtol, V), False
    except CholeskyUpdateError:
        if not (np.isfinite(L).all() and np.isfinite(X).all()):
            raise
        X2 = X[:, None] if X.ndim == 1 else X
        P = L @ L.T + weight * (X2 @ X2.T)
        return nearest_pd_cholesky(P), True
