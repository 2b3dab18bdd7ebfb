"""Centre-of-sets type reduction of an interval type-2 rule base.

Given M rules with firing intervals ``[f_i, F_i]`` (lower, upper) and
consequent centroid intervals ``[c_l^i, c_r^i]``, centre-of-sets type
reduction (paper eq. 28-30) gives the interval

    y_l = min  sum_i f_i c_l^i / sum_i f_i     over f_i in [f_lower_i, f_upper_i]
    y_r = max  sum_i f_i c_r^i / sum_i f_i

A linear-fractional function over a box attains its extrema at a vertex,
and (Karnik and Mendel) the optimal vertex for ``y_l`` gives the *upper*
firing to the rules whose ``c_l`` lies below ``y_l`` and the *lower* firing
to the others.  With the rules sorted by ``c_l`` ascending, that vertex is
a "switch point" L (paper eq. 29):

    y_l(L) = (sum_{i<=L} F_i c_i + sum_{i>L} f_i c_i) / (sum_{i<=L} F_i + sum_{i>L} f_i)

and ``y_l = min_L y_l(L)``; ``y_r`` is the same with lower and upper
swapped and a max (eq. 30).  Three methods are offered, all exact (they
return the same optimum up to floating-point rounding):

``"exact"`` (default)
    Non-iterative: sort once, prefix sums (``cumsum`` over the rule axis)
    give ``y_l(L)`` for every L = 0..M in O(M), take the min.  Fully
    vectorized, no data-dependent loop.
``"km"``
    The Karnik-Mendel iteration: start from the mean firing, locate the
    switch point bracketing the current estimate, recompute, until the
    switch point repeats (converges in at most M iterations).
``"ekm"``
    Enhanced KM (Wu and Mendel 2009): initial switch points
    ``round(M/2.4)`` (left) and ``round(M/1.7)`` (right), incremental
    updates of numerator and denominator.

Conventions and edge cases (documented because they are choices):

* Switch points count rules: "L" is the number of sorted rules that get the
  upper firing for ``y_l`` (L = 0..M); a candidate whose denominator is zero
  (every weight zero) is infeasible and skipped.
* A rule with ``f_upper == 0`` never contributes; KM/EKM clamp their switch
  point so that at least one rule with positive upper firing sits on the
  "upper" side, which keeps every denominator positive even when rounding
  puts the estimate a hair outside the bracketing centroids.
* A batch row whose *every* upper firing is zero has no type-reduced set (the
  ratio is 0/0); :func:`km_cos` raises :class:`ParameterError` for it.  The
  controllers in :mod:`t2biped.fuzzy.system` never produce such rows: they
  rescale firings in log space so that the largest upper firing is 1.
* Rounding: ``round(x)`` in EKM is round-half-up, ``floor(x + 0.5)``; the
  initial point only affects the iteration count, never the result.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from t2biped.errors import ParameterError
from t2biped.fuzzy.sets import as_real_array

__all__ = ["km_cos", "weighted_average", "METHODS"]

Method = Literal["exact", "km", "ekm"]
METHODS: tuple[str, ...] = ("exact", "km", "ekm")


# --------------------------------------------------------------------------
# Kernels on rules already sorted by centroid.  Layout: rules FIRST, shape
# (M, n) for n rule bases, centroids ascending along axis 0, c of shape
# (M, 1) when shared by the batch.  Rules-first makes every prefix sum a
# cumsum over axis 0, i.e. n-long contiguous vector adds, which is several
# times faster than cumsum along a short last axis.  Each kernel returns
# the min over switch points of the left-type ratio; the right end point is
# obtained by the mirror identity y_r(c) = -y_l(-c) (order reversed), so
# every method is written once.  No validation here: the callers (km_cos,
# the controllers) validate once per call.
# --------------------------------------------------------------------------


_LOOP_MIN_COLS: int = 256
"""Batch width from which a prefix sum runs as a Python loop over rules.

``np.cumsum(x, axis=0)`` does not vectorize across columns (about 3 ns per
element); a loop of ``np.add`` over rows does (about 1 us per row plus
0.4 ns per element), so the loop wins for wide batches and loses for a
single long rule base such as the centroid grid."""


def _cumsum0(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out[i] = sum_{i' <= i} x[i']`` along axis 0 (``out`` may be a view)."""
    if x.shape[1] >= _LOOP_MIN_COLS:
        np.copyto(out[0], x[0])
        for i in range(1, x.shape[0]):
            np.add(out[i - 1], x[i], out=out[i])
    else:
        np.cumsum(x, axis=0, out=out)
    return out


def _suffix_sum(x: np.ndarray) -> np.ndarray:
    """``out[L] = sum_{i >= L} x[i]`` along axis 0, L = 0..M-1 (no cancellation)."""
    out = np.empty_like(x)
    _cumsum0(x[::-1], out[::-1])
    return out


def _exact_left_sorted(fl: np.ndarray, fu: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact ``y_l`` by enumerating every switch point L = 0..M with prefix sums.

    Candidate L uses ``F`` (upper) for the first L sorted rules and ``f``
    (lower) for the rest: numerator = prefix(F c)[L] + suffix(f c)[L], and
    likewise the denominator.  Suffix sums are taken by a reversed cumsum
    rather than ``total - prefix`` so that no cancellation enters.
    """
    m, n = fl.shape
    num = np.zeros((m + 1, n))
    den = np.zeros((m + 1, n))
    _cumsum0(fu * c, num[1:])
    _cumsum0(fu, den[1:])
    num[:m] += _suffix_sum(fl * c)
    den[:m] += _suffix_sum(fl)
    # A zero denominator (all weights zero) is an infeasible vertex: +inf so
    # that it never wins the min.  L = M is feasible whenever any F > 0.
    vals = np.full_like(num, np.inf)
    np.divide(num, den, out=vals, where=den > 0.0)
    return vals.min(axis=0)


def _first_positive_count(fu: np.ndarray) -> np.ndarray:
    """Smallest switch count that puts a rule with ``F > 0`` on the upper side."""
    return np.argmax(fu > 0.0, axis=0) + 1


def _ratio_at(fl: np.ndarray, fu: np.ndarray, c: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``y_l(k)``: upper firing for the first ``k`` sorted rules, lower after."""
    w = np.where(np.arange(fl.shape[0])[:, None] < k, fu, fl)
    return (w * c).sum(axis=0) / w.sum(axis=0)


def _km_left_sorted(fl: np.ndarray, fu: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Karnik-Mendel iteration for ``y_l`` on sorted rules (vectorized over rule bases).

    Step 1: y from the mean firing (f + F)/2.  Step 2: k = number of
    centroids <= y (the switch point bracketing y, c_k <= y <= c_{k+1}).
    Step 3: y = y_l(k).  Repeat 2-3 until k repeats.  KM converges in at
    most M iterations; the cap M + 2 only guards against a one-ulp
    oscillation when y lands exactly on a tied centroid, where both
    candidate switch points give the same value.
    """
    m, n = fl.shape
    w = 0.5 * (fl + fu)
    y = (w * c).sum(axis=0) / w.sum(axis=0)
    kmin = _first_positive_count(fu)
    k = np.full(n, -1)
    for _ in range(m + 2):
        k_new = np.maximum((c <= y).sum(axis=0), kmin)
        if np.array_equal(k_new, k):
            break
        k = k_new
        y = _ratio_at(fl, fu, c, k)
    return y


def _ekm_left_sorted(fl: np.ndarray, fu: np.ndarray, c: np.ndarray, k0: int) -> np.ndarray:
    """Enhanced KM for ``y_l`` on sorted rules, initial switch count ``k0``.

    Keeps numerator ``a`` and denominator ``b`` and updates them with the
    rules whose weight changes between switch counts k and k':
    a' = a + sum_{k <= i < k'} (F_i - f_i) c_i (the sign comes with the
    order of the prefix-sum difference), same for b.  Stops when k' == k.
    """
    m, n = fl.shape
    kmin = _first_positive_count(fu)
    k = np.clip(np.full(n, k0), kmin, m)
    w = np.where(np.arange(m)[:, None] < k, fu, fl)
    a = (w * c).sum(axis=0)
    b = w.sum(axis=0)
    d = fu - fl
    pa = np.zeros((m + 1, n))
    pb = np.zeros((m + 1, n))
    _cumsum0(d * c, pa[1:])
    _cumsum0(d, pb[1:])
    cols = np.arange(n)
    y = a / b
    for _ in range(m + 2):
        k_new = np.maximum((c <= y).sum(axis=0), kmin)
        if np.array_equal(k_new, k):
            break
        a = a + (pa[k_new, cols] - pa[k, cols])
        b = b + (pb[k_new, cols] - pb[k, cols])
        k = k_new
        y = a / b
    return y


def _round_half_up(x: float) -> int:
    return int(math.floor(x + 0.5))


def _left_right_sorted(
    fl_l: np.ndarray,
    fu_l: np.ndarray,
    c_l: np.ndarray,
    fl_r: np.ndarray,
    fu_r: np.ndarray,
    c_r: np.ndarray,
    method: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Both end points, rules-first arrays sorted by ``c_l`` (left) and ``c_r`` (right).

    The right end point is computed as ``-y_l`` of the mirrored problem
    (centroids negated, order reversed so that they ascend again).
    """
    m = fl_l.shape[0]
    cr_m = -c_r[::-1]
    flr_m = fl_r[::-1]
    fur_m = fu_r[::-1]
    if method == "exact":
        return _exact_left_sorted(fl_l, fu_l, c_l), -_exact_left_sorted(flr_m, fur_m, cr_m)
    if method == "km":
        return _km_left_sorted(fl_l, fu_l, c_l), -_km_left_sorted(flr_m, fur_m, cr_m)
    if method == "ekm":
        # EKM's right start: the first round(M/1.7) rules (ascending c_r) get
        # the lower firing; in the mirrored order that is M - round(M/1.7)
        # rules with the upper firing first.
        k_left = _round_half_up(m / 2.4)
        k_right = m - _round_half_up(m / 1.7)
        return (
            _ekm_left_sorted(fl_l, fu_l, c_l, k_left),
            -_ekm_left_sorted(flr_m, fur_m, cr_m, k_right),
        )
    raise ParameterError(f"method must be one of {METHODS}, got {method!r}")


def _sort_by(c: np.ndarray, shared: bool, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sort ``c`` and ``arrays`` (rules-first, (M, n)) by ``c`` along axis 0.

    When the centroids are shared by every rule base (``shared``, c of
    shape (M, 1)), one argsort serves the whole batch.
    """
    if shared:
        order = np.argsort(c[:, 0], kind="stable")
        return (c[order],) + tuple(a[order] for a in arrays)
    order = np.argsort(c, axis=0, kind="stable")
    return (np.take_along_axis(c, order, axis=0),) + tuple(
        np.take_along_axis(a, order, axis=0) for a in arrays
    )


#: Firings whose largest entry (per rule base) lies outside
#: [2**-_SAFE_EXP, 2**_SAFE_EXP], and centroids beyond 2**_SAFE_EXP in
#: magnitude, are rescaled by a power of two before reduction.
_SAFE_EXP = 500


def _rescale_firings(*firings: np.ndarray) -> tuple[np.ndarray, ...]:
    """Scale each row (rule base, last axis) of the firing arrays by the power
    of two that brings the row's largest value of the *last* array near 1,
    when some row is out of the safe range; otherwise return them as given."""
    top = firings[-1].max(axis=-1, keepdims=True)
    safe = (top == 0.0) | ((top <= 2.0 ** _SAFE_EXP) & (top >= 2.0 ** -_SAFE_EXP))
    if safe.all():
        return firings
    exp = np.where(safe, 0, np.frexp(top)[1])
    return tuple(np.ldexp(f, -exp) for f in firings)


def _big_exponent(*centroids: np.ndarray) -> int:
    """The binary exponent of the largest |centroid| when it exceeds
    2**_SAFE_EXP (the sums of firing x centroid could overflow), else 0."""
    top = max(float(np.abs(c).max(initial=0.0)) for c in centroids)
    return int(np.frexp(top)[1]) if top > 2.0 ** _SAFE_EXP else 0


def km_cos(
    f_lower: ArrayLike,
    f_upper: ArrayLike,
    c_left: ArrayLike,
    c_right: ArrayLike,
    method: Method = "exact",
) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Centre-of-sets type reduction: the interval ``(y_l, y_r)`` of eq. 28-30.

    Parameters
    ----------
    f_lower, f_upper:
        Lower and upper firing strengths, ``0 <= f_lower <= f_upper``,
        rules on the last axis, any leading batch axes (broadcast).
    c_left, c_right:
        Left and right end points of each rule's consequent centroid
        interval, ``c_left <= c_right``, broadcast against the firings
        (a 1-D array of M centroids shared by the batch is sorted once).
    method:
        ``"exact"`` (prefix sums over every switch point), ``"km"`` or
        ``"ekm"``; see the module docstring.  All give the same result to
        rounding.

    Returns
    -------
    (y_l, y_r):
        Arrays of the broadcast batch shape (NumPy scalars for a single rule
        base), in the unit of the centroids; ``y_l <= y_r`` and both lie in
        ``[min c_left, max c_right]``.

    Raises
    ------
    ParameterError
        Non-finite values, negative or inverted firing intervals, inverted
        centroid intervals, shapes that do not broadcast, no rule axis, or a
        rule base whose every upper firing is zero (0/0: no output defined).
    """
    if method not in METHODS:
        raise ParameterError(f"method must be one of {METHODS}, got {method!r}")
    names = ("f_lower", "f_upper", "c_left", "c_right")
    arrs = [as_real_array(a, nm) for a, nm in zip((f_lower, f_upper, c_left, c_right), names)]
    for a, nm in zip(arrs, names):
        if a.ndim == 0:
            raise ParameterError(f"{nm} needs a rule axis (last axis); got a scalar")
        if not np.isfinite(a).all():
            raise ParameterError(f"{nm} must be finite")
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrs))
    except ValueError as exc:
        shapes = ", ".join(f"{nm}{a.shape}" for a, nm in zip(arrs, names))
        raise ParameterError(f"f_lower, f_upper, c_left, c_right do not broadcast: {shapes}") from exc
    fl, fu, cl, cr = arrs
    if (fl < 0.0).any():
        raise ParameterError("f_lower must be >= 0")
    if (np.broadcast_to(fu, shape) < np.broadcast_to(fl, shape)).any():
        raise ParameterError("f_upper must be >= f_lower elementwise")
    if (np.broadcast_to(cr, shape) < np.broadcast_to(cl, shape)).any():
        raise ParameterError("c_right must be >= c_left elementwise")
    m = shape[-1]
    batch = shape[:-1]
    n = int(np.prod(batch, dtype=np.int64)) if batch else 1
    fl2 = np.broadcast_to(fl, shape).reshape(n, m)
    fu2 = np.broadcast_to(fu, shape).reshape(n, m)
    if not (fu2 > 0.0).any(axis=-1).all():
        bad = int((~(fu2 > 0.0).any(axis=-1)).sum())
        raise ParameterError(
            f"f_upper is zero for every rule in {bad} rule base(s): the type-reduced "
            "set is undefined (0/0); rescale firings (e.g. in log space) before reducing"
        )
    # The type-reduced set is invariant under scaling all firings of a rule
    # base by one positive factor, and equivariant under scaling all
    # centroids; firings near the float limit would overflow the prefix sums
    # (inf/inf = NaN) and subnormal ones lose precision. Rescale by powers of
    # two (exact: bit-identical results for inputs that need no rescaling).
    fl2, fu2 = _rescale_firings(fl2, fu2)
    c_exp = _big_exponent(cl, cr)
    if c_exp:
        cl, cr = np.ldexp(cl, -c_exp), np.ldexp(cr, -c_exp)
    # Rules-first layout for the kernels (see the kernel section).
    fl2 = np.ascontiguousarray(fl2.T)
    fu2 = np.ascontiguousarray(fu2.T)
    cl_shared = cl.size == m
    cr_shared = cr.size == m
    cl2 = cl.reshape(m, 1) if cl_shared else np.ascontiguousarray(np.broadcast_to(cl, shape).reshape(n, m).T)
    cr2 = cr.reshape(m, 1) if cr_shared else np.ascontiguousarray(np.broadcast_to(cr, shape).reshape(n, m).T)
    csl, fll, ful = _sort_by(cl2, cl_shared, fl2, fu2)
    csr, flr, fur = _sort_by(cr2, cr_shared, fl2, fu2)
    yl, yr = _left_right_sorted(fll, ful, csl, flr, fur, csr, method)
    if c_exp:
        yl, yr = np.ldexp(yl, c_exp), np.ldexp(yr, c_exp)
    return yl.reshape(batch)[()], yr.reshape(batch)[()]


def weighted_average(f: ArrayLike, c: ArrayLike) -> np.ndarray | float:
    """Type-1 centre-of-sets output ``sum_i f_i c_i / sum_i f_i`` over the last axis.

    This is what :func:`km_cos` reduces to when ``f_lower == f_upper`` and
    ``c_left == c_right``.  Raises :class:`ParameterError` for negative
    firings or a rule base whose firings are all zero.
    """
    fa = as_real_array(f, "f")
    ca = as_real_array(c, "c")
    if fa.ndim == 0 or ca.ndim == 0:
        raise ParameterError("f and c need a rule axis (last axis)")
    if not (np.isfinite(fa).all() and np.isfinite(ca).all()):
        raise ParameterError("f and c must be finite")
    if (fa < 0.0).any():
        raise ParameterError("f must be >= 0")
    try:
        shape = np.broadcast_shapes(fa.shape, ca.shape)
    except ValueError as exc:
        raise ParameterError(f"f{fa.shape} and c{ca.shape} do not broadcast") from exc
    # Scale-invariant in f, equivariant in c: rescale by powers of two (see km_cos).
    (fa,) = _rescale_firings(np.broadcast_to(fa, shape))
    c_exp = _big_exponent(ca)
    if c_exp:
        ca = np.ldexp(ca, -c_exp)
    den = np.sum(fa, axis=-1)
    if (den <= 0.0).any():
        raise ParameterError("f is zero for every rule in some rule base: output undefined (0/0)")
    out = np.sum(fa * ca, axis=-1) / den
    return (np.ldexp(out, c_exp) if c_exp else out)[()]
