"""Thin, low-overhead wrappers around the LAPACK/BLAS kernels the filters use.

The filters run on small matrices (n = 2 ... 50), where the Python-side
overhead of ``scipy.linalg.solve_triangular`` / ``qr`` / ``cholesky``
(argument checking, ``asarray_chkfinite``, dispatch; 5-15 us per call) is
larger than the arithmetic. These wrappers call the BLAS/LAPACK routines of
``scipy.linalg.blas`` / ``scipy.linalg.lapack`` directly (about 1-3 us) and
pass C-ordered arrays as their Fortran-ordered transposes so that f2py
makes no copy. They do **not** check for NaN/inf: the filters check their
results once per step instead.

All triangular factors here are *lower* triangular unless a name says
otherwise, matching ``P = S S^T``.
"""

from __future__ import annotations

from functools import lru_cache

import math

import numpy as np
from scipy.linalg import blas, lapack

_dtrsm = blas.dtrsm
_dtrsv = blas.dtrsv
_dgeqrf = lapack.dgeqrf
_dpotrf = lapack.dpotrf
_add_reduce = np.add.reduce


def all_finite(a: np.ndarray) -> bool:
    """True iff every entry of ``a`` is finite.

    Uses the sum (NaN and inf propagate; a finite sum that overflows to inf
    means entries near 1e308, which are rejected too): about 4x cheaper than
    ``np.isfinite(a).all()`` on the small arrays of a filter step.
    """
    return math.isfinite(_add_reduce(a, axis=None))


@lru_cache(maxsize=64)
def _triu_mask(n: int) -> np.ndarray:
    """0/1 upper-triangular mask (n, n); multiplying by it is cheaper than np.triu."""
    mask = np.triu(np.ones((n, n)))
    mask.setflags(write=False)
    return mask


@lru_cache(maxsize=64)
def identity(n: int) -> np.ndarray:
    """Read-only identity matrix (n, n), cached."""
    eye = np.eye(n)
    eye.setflags(write=False)
    return eye


def solve_lower(L: np.ndarray, B: np.ndarray, trans: bool = False) -> np.ndarray:
    """Solve ``L X = B`` (or ``L^T X = B`` if ``trans``) for lower-triangular ``L``.

    ``B`` has shape (n,) or (n, k). Only the lower triangle of ``L`` is read.
    One BLAS call (``dtrsv`` / ``dtrsm``); no finiteness check.
    """
    if L.flags.c_contiguous:
        # L.T is the same memory in Fortran order and is *upper* triangular;
        # op(L.T) = L means trans_a = 1.
        a, lower, t = L.T, 0, 0 if trans else 1
    else:
        a, lower, t = L, 1, 1 if trans else 0
    if B.ndim == 1:
        return _dtrsv(a, B, lower=lower, trans=t)
    return _dtrsm(1.0, a, B, lower=lower, trans_a=t)


def solve_upper(U: np.ndarray, B: np.ndarray, trans: bool = False) -> np.ndarray:
    """Solve ``U X = B`` (or ``U^T X = B`` if ``trans``) for upper-triangular ``U``.

    ``B`` has shape (n,) or (n, k); only the upper triangle of ``U`` is read.
    """
    if U.flags.c_contiguous:
        a, lower, t = U.T, 1, 0 if trans else 1
    else:
        a, lower, t = U, 0, 1 if trans else 0
    if B.ndim == 1:
        return _dtrsv(a, B, lower=lower, trans=t)
    return _dtrsm(1.0, a, B, lower=lower, trans_a=t)


def qr_upper(A: np.ndarray) -> np.ndarray:
    """Upper-triangular ``R`` (n, n) of the QR factorization of ``A`` (M, n), M >= n.

    ``A^T A = R^T R``. One LAPACK ``dgeqrf`` call; ``Q`` is never formed.
    The diagonal of ``R`` may have either sign.
    """
    n = A.shape[1]
    qr = _dgeqrf(A)[0]
    return qr[:n] * _triu_mask(n)


def chol_lower(P: np.ndarray) -> tuple[np.ndarray, int]:
    """Lower Cholesky factor of symmetric ``P`` and the LAPACK ``info``.

    ``info == 0`` on success; ``info = j > 0`` means the leading minor of
    order j is not positive definite (the factor is then unusable).
    Only the lower triangle of ``P`` is read; the factor's upper triangle
    is zeroed.
    """
    c, info = _dpotrf(P, lower=1, clean=1)
    return c, int(info)


def tril_sign_normalized(S: np.ndarray) -> np.ndarray:
    """Copy of the lower-triangular ``S`` with its columns' signs flipped so
    that the diagonal is non-negative. ``S S^T`` is unchanged; the result is
    the (unique) Cholesky factor when ``S`` is nonsingular."""
    d = np.diagonal(S)
    sign = np.where(d < 0.0, -1.0, 1.0)
    return S * sign
