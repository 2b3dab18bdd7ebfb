"""The scalar inference's numbers for many inputs at once: the closed loop's batch path.

The loop steps B runs together, and each run's trunk command must not depend
on the batch it is in: a matrix product or a pairwise sum rounds with the
batch's shape, and the closed loop carries a last-bit difference into a run's
numbers (the particle filter's resampling turns 1e-17 into 1e-8). The
controllers' own batch path (:meth:`~t2biped.fuzzy.t2flc.T2FLC.interval`) is
such a path. This one performs, for every input, the very operations of the
scalar path (``T1FLC._scalar``, ``T2FLC._interval_scalar``), elementwise over
the batch and in the same order:

* the log grades as ``(-k * d) * d`` per set, their maximum, ``math.exp`` of
  each shifted grade (NumPy's ``exp`` may differ from the C library's by an ulp);
* the product t-norm ``a * h``, ankle-major;
* every sum as the scalar path's left-to-right sum from zero
  (``np.cumsum`` is sequential; a zero column in front stands for Python's
  ``sum`` start and the ``0.0`` accumulators; padding zeros at a group's end
  add exact zeros to a non-negative sum);
* the exact type reduction's two switch-point sweeps as a loop over the
  consequent groups with a per-input "not yet stopped" mask (the ``break``).

So ``many(flc, xh, xa)[b]`` equals ``flc(xh[b], xa[b])`` bit for bit
(``tests/test_fuzzy_exact_batch.py`` checks that over random inputs, edges and
both presets), at a fraction of B scalar calls' cost.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["supports", "many"]


def supports(flc: Any) -> bool:
    """Whether :func:`many` reproduces ``flc``'s scalar path: a T1FLC, or a T2FLC with exact type reduction."""
    from .t1flc import T1FLC
    from .t2flc import T2FLC

    return type(flc) is T1FLC or (type(flc) is T2FLC and flc.method == "exact")


def many(flc: Any, y_hip: np.ndarray, y_ankle: np.ndarray) -> np.ndarray:
    """``flc(y_hip[b], y_ankle[b])`` for every b, (B,) finite float arrays -> (B,) (the scalar path's numbers)."""
    from .t1flc import T1FLC

    xh = _clip(np.asarray(y_hip, dtype=float), flc._clip_h)
    xa = _clip(np.asarray(y_ankle, dtype=float), flc._clip_a)
    if type(flc) is T1FLC:
        return _t1(flc, xh, xa)
    yl, yr = _t2_interval(flc, xh, xa)
    return 0.5 * (yl + yr)


def _clip(x: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    lo, hi = bounds
    return np.where(x < lo, lo, np.where(x > hi, hi, x))


def _exp(a: np.ndarray) -> np.ndarray:
    """``math.exp`` of every element (the scalar path's exponential, not NumPy's)."""
    return np.fromiter(map(math.exp, a.ravel().tolist()), dtype=float, count=a.size).reshape(a.shape)


def _seq_sum(terms: np.ndarray) -> np.ndarray:
    """Left-to-right sums over the last axis, from zero: Python's ``sum`` and ``acc += t`` loops."""
    zero = np.zeros(terms.shape[:-1] + (1,))
    return np.cumsum(np.concatenate([zero, terms], axis=-1), axis=-1)[..., -1]


def _group_sums(f: np.ndarray, groups: list[list[int]]) -> np.ndarray:
    """(B, G): each group's firings summed in the group's order (zeros padded at its end)."""
    B, pad = f.shape[0], f.shape[1]
    width = max(len(g) for g in groups)
    index = np.array([g + [pad] * (width - len(g)) for g in groups])
    padded = np.concatenate([f, np.zeros((B, 1))], axis=1)
    return _seq_sum(padded[:, index])


def _t1(flc: Any, xh: np.ndarray, xa: np.ndarray) -> np.ndarray:
    def grades(x: np.ndarray, means: tuple, k: float) -> np.ndarray:
        d = x[:, None] - np.asarray(means)[None, :]
        log = (-k * d) * d
        return _exp(log - log.max(axis=1, keepdims=True))

    gh, ga = grades(xh, flc._sh, flc._kh), grades(xa, flc._sa, flc._ka)
    f = (ga[:, :, None] * gh[:, None, :]).reshape(xh.size, -1)
    F = _group_sums(f, flc._groups)
    num = _seq_sum(F * np.asarray(flc._gc_list)[None, :])
    return num / _seq_sum(F)


def _log_it2(x: np.ndarray, sets: tuple, k: float) -> tuple[np.ndarray, np.ndarray]:
    """``_log_it2_scalar`` elementwise: (B, n_sets) log upper and lower grades."""
    m1, m2, mid = (np.asarray(col)[None, :] for col in zip(*sets))
    xc = x[:, None]
    d1, d2 = xc - m1, xc - m2
    below, above = xc < m1, xc > m2
    d = np.where(below, d1, d2)
    upper = np.where(below | above, (-k * d) * d, 0.0)
    dl = np.where(xc <= mid, d2, d1)
    return upper, (-k * dl) * dl


def _t2_interval(flc: Any, xh: np.ndarray, xa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    B = xh.size
    luh, llh = _log_it2(xh, flc._sh, flc._kh)
    lua, lla = _log_it2(xa, flc._sa, flc._ka)
    sh, sa = luh.max(axis=1, keepdims=True), lua.max(axis=1, keepdims=True)
    uh, lh, ua, la = _exp(luh - sh), _exp(llh - sh), _exp(lua - sa), _exp(lla - sa)
    FU = _group_sums((ua[:, :, None] * uh[:, None, :]).reshape(B, -1), flc._groups_l)
    FL = _group_sums((la[:, :, None] * lh[:, None, :]).reshape(B, -1), flc._groups_l)
    cl = np.asarray(flc._cl_list)
    den = _seq_sum(FL)
    num_l = _seq_sum(FL * cl[None, :])
    num_r = _seq_sum(FL * np.asarray(flc._cr_by_left)[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        yl = _sweep(np.where(den > 0.0, num_l / den, math.inf), num_l, den, FU - FL, range(cl.size), cl, True)
        yr = _sweep(np.where(den > 0.0, num_r / den, -math.inf), num_r, den, FU - FL, flc._r_desc,
                    flc._cr_desc, False)
    return yl, yr


def _sweep(y: np.ndarray, num: np.ndarray, den: np.ndarray, delta: np.ndarray, order: Any, centroids: Any,
           left: bool) -> np.ndarray:
    """One end point's switch sweep: groups in ``order`` take their upper firing while that moves the
    ratio (c < y for the left end, c > y for the right), each input stopping at its own break."""
    going = np.ones(y.shape, dtype=bool)
    for i, c in zip(order, centroids):
        going &= ~((c >= y) if left else (c <= y))
        if not going.any():
            break
        d = delta[:, i]
        num = np.where(going, num + d * c, num)
        den = np.where(going, den + d, den)
        moved = going & (den > 0.0)
        y = np.where(moved, num / den, y)
    return y
