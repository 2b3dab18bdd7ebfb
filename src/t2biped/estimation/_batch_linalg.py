r"""Batched (stacked) linear algebra for the batched filters: B small matrices at once.

Every function takes stacks of shape (B, ...) and works on all B matrices
with a constant number of NumPy calls (no Python loop over the batch on
the normal path). A factorization that fails fails *per matrix*: the
Cholesky kernel used here reports which matrices of the stack are not
positive definite instead of raising for the whole stack.

Batch-size invariance. The lockstep Monte Carlo loop needs run b's numbers
bit for bit the same whatever the batch size and b's place in it, so every
function here works matrix by matrix in the kernels: stacked ``np.matmul``
on (B, ., .) arrays (NumPy loops over the stack, one BLAS call per matrix),
the stacked LAPACK gufuncs (``np.linalg.qr``, ``cholesky``, ``solve``,
``eigh``: one LAPACK call per matrix on a copy of it) and elementwise
arithmetic. Never a 2-D product over the stacked rows, nor a reduction
whose order depends on the stack (``einsum``'s inner loops may run along
the stack or along the summed index depending on the shapes).

Triangular solves: ``scipy.linalg.solve_triangular`` is not batched.
:func:`solve_lower_batch` and :func:`solve_upper_batch` loop over the
stack with one BLAS ``dtrsv``/``dtrsm`` per matrix, the single-run filters'
own kernel (~3 us per 12 x 12 system): one code path at every batch size,
linear in B. (Before: ``np.linalg.solve`` below 8 matrices and an
``einsum`` substitution above, which rounded differently with the batch
size. ``np.linalg.solve`` alone is invariant too, but its pivoted LU moves
the EKF's finite-difference Jacobians off the single-run filter's by
~1e-11; a term-by-term substitution is invariant and close to the single
run, but ~0.1 ms per stack even at B = 1.)
"""

from __future__ import annotations

import numpy as np

from ..errors import T2BipedError
from ._linalg import solve_lower, solve_upper

try:  # the gufunc behind np.linalg.cholesky: NaN for a failed matrix instead of raising
    from numpy.linalg import _umath_linalg as _uml

    _cholesky_lo = _uml.cholesky_lo
except (ImportError, AttributeError):  # pragma: no cover - other NumPy layouts
    _cholesky_lo = None

__all__ = ["chol_lower_batch", "solve_lower_batch", "solve_upper_batch", "qr_r_batch",
           "nearest_pd_cholesky_batch", "cholupdate_batch", "BatchCholeskyUpdateError"]

_EPS = float(np.finfo(float).eps)
#: Kept for the tests' batch sizes (the stack size at which a vectorized substitution
#: used to take over); every stack now goes through np.linalg.solve (batch invariant).
SUBSTITUTION_MIN_BATCH = 8


class BatchCholeskyUpdateError(T2BipedError, np.linalg.LinAlgError):
    """NaN/inf met in a batched Cholesky modification; ``runs`` lists the stack indices."""

    def __init__(self, message: str, runs: np.ndarray) -> None:
        super().__init__(message)
        self.runs = np.asarray(runs)


def chol_lower_batch(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower Cholesky factors of a stack ``P`` (B, n, n) and a mask ``ok`` (B,).

    ``ok[b]`` is False where ``P[b]`` is not positive definite (its factor
    is then NaN). Only the lower triangles are read.
    """
    if _cholesky_lo is not None:
        with np.errstate(invalid="ignore"):
            L = _cholesky_lo(P)
    else:  # pragma: no cover
        try:
            L = np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            L = np.full_like(P, np.nan)
            for b in range(P.shape[0]):
                try:
                    L[b] = np.linalg.cholesky(P[b])
                except np.linalg.LinAlgError:
                    pass
    d = np.diagonal(L, axis1=-2, axis2=-1)
    ok = (d > 0.0).all(axis=-1)  # NaN compares False
    return L, ok


def _solve_each(T: np.ndarray, B: np.ndarray, solve) -> np.ndarray:
    """``solve(T[b], B[b])`` matrix by matrix: one BLAS ``dtrsv``/``dtrsm`` per matrix,
    the single-run filters' kernel (:mod:`._linalg`), so a matrix's solution does not
    depend on the stack it sits in."""
    S, n, k = T.shape[0], T.shape[1], B.shape[-1]
    X = np.empty((S, n, k))
    if k == 1:
        for b in range(S):
            X[b, :, 0] = solve(T[b], np.array(B[b, :, 0]))
    else:
        for b in range(S):
            X[b] = solve(T[b], B[b])
    return X


def solve_lower_batch(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve ``L[b] X[b] = B[b]`` for lower-triangular ``L`` (S, n, n), ``B`` (S, n, k).

    One triangular BLAS solve per matrix (batch-size invariant)."""
    return _solve_each(L, B, solve_lower)


def solve_upper_batch(U: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve ``U[b] X[b] = B[b]`` for upper-triangular ``U`` (S, n, n), ``B`` (S, n, k).

    One triangular BLAS solve per matrix (batch-size invariant)."""
    return _solve_each(U, B, solve_upper)


def qr_r_batch(A: np.ndarray) -> np.ndarray:
    """Upper-triangular ``R`` (S, n, n) of the QR factorizations of ``A`` (S, M, n), M >= n.

    ``A[b]^T A[b] = R[b]^T R[b]``; diagonal signs arbitrary (LAPACK's, as
    in the single-run :func:`~t2biped.estimation._linalg.qr_upper`).
    """
    return np.linalg.qr(A, mode="r")


def nearest_pd_cholesky_batch(P: np.ndarray, floor_rtol: float | None = None) -> np.ndarray:
    """Batched :func:`~t2biped.estimation.cholupdate.nearest_pd_cholesky`: (S, n, n) -> (S, n, n).

    Each ``P[b]`` is symmetrized and factored; those that fail get their
    eigenvalues clipped at ``floor_rtol * max|lambda|`` (default 10 n eps)
    and are re-factored. ``P`` must be finite and no ``P[b]`` all zero.
    """
    n = P.shape[-1]
    Ps = 0.5 * (P + np.swapaxes(P, -1, -2))
    L, ok = chol_lower_batch(Ps)
    if ok.all():
        return L
    bad = np.flatnonzero(~ok)
    lam, vec = np.linalg.eigh(Ps[bad])
    scale = np.abs(lam).max(axis=-1, keepdims=True)
    floor = (10.0 * n * _EPS if floor_rtol is None else floor_rtol) * scale
    lam = np.maximum(lam, floor)
    Pc = (vec * lam[:, None, :]) @ np.swapaxes(vec, -1, -2)
    Lb, okb = chol_lower_batch(0.5 * (Pc + np.swapaxes(Pc, -1, -2)))
    if not okb.all():  # pragma: no cover - a clipped spectrum always factors
        Lb2, _ = chol_lower_batch(Pc + floor[:, :, None] * np.eye(n))
        Lb = np.where(okb[:, None, None], Lb, Lb2)
    L[bad] = Lb
    return L


def cholupdate_batch(L: np.ndarray, X: np.ndarray, weight: float, *, rtol: float | None = None,
                     V: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    r"""Batched rank-k Cholesky modification with per-matrix recovery.

    For each b: lower-triangular ``L'[b]`` with
    ``L'[b] L'[b]^T = L[b] L[b]^T + weight X[b] X[b]^T``, by the core-matrix
    method of :mod:`.cholupdate` (Gill, Golub, Murray and Saunders 1974)::

        V = L^-1 X,   G = chol(I + w V V^T),   L' = L G

    vectorized over the stack and the k columns. A downdate whose core
    Cholesky fails, or whose smallest squared pivot is ``<= rtol`` (default
    10 n eps), is redone for *that matrix only* from the full matrix
    ``L L^T + w X X^T`` projected onto the positive-definite cone
    (:func:`nearest_pd_cholesky_batch`).

    Parameters
    ----------
    L : (S, n, n) array
        Nonsingular lower-triangular factors.
    X : (S, n) or (S, n, k) array
        Modification vectors.
    weight : float
        Either sign (+1 update, -1 downdate, or a UT weight).
    V : (S, n, k) array, optional
        ``L^-1 X`` if the caller has it (saves the triangular solve).

    Returns
    -------
    (L', recovered)
        ``L'`` (S, n, n); ``recovered`` (S,) bool marks the re-factored matrices.

    Raises
    ------
    BatchCholeskyUpdateError
        If a matrix whose modification failed has NaN/inf in ``L`` or ``X``
        (``runs`` names them); nothing is recovered from NaN.
    """
    S, n = L.shape[0], L.shape[1]
    X3 = X[:, :, None] if X.ndim == 2 else X
    recovered = np.zeros(S, dtype=bool)
    if weight == 0.0:
        return L, recovered
    if V is None:
        V = solve_lower_batch(L, X3)
    elif V.ndim == 2:
        V = V[:, :, None]
    core = V @ np.swapaxes(V, -1, -2)
    core *= weight
    core += np.eye(n)
    G, ok = chol_lower_batch(core)
    if weight < 0.0:
        tol = 10.0 * n * _EPS if rtol is None else rtol
        with np.errstate(invalid="ignore"):
            ok &= np.diagonal(G, axis1=1, axis2=2).min(axis=1) ** 2 > tol
    Lp = L @ G
    if ok.all():
        return Lp, recovered
    bad = np.flatnonzero(~ok)
    finite = np.isfinite(L[bad]).all(axis=(1, 2)) & np.isfinite(X3[bad]).all(axis=(1, 2))
    if not finite.all():
        raise BatchCholeskyUpdateError(
            f"cholupdate_batch: non-finite values (NaN or inf) in L or X of matrices {bad[~finite].tolist()}",
            bad[~finite])
    Lb, Xb = L[bad], X3[bad]
    P = Lb @ np.swapaxes(Lb, -1, -2) + weight * (Xb @ np.swapaxes(Xb, -1, -2))
    Lp[bad] = nearest_pd_cholesky_batch(P)
    recovered[bad] = True
    return Lp, recovered
