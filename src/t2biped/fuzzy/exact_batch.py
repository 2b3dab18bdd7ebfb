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

from .t1flc import T1FLC
from .t2flc import T2FLC

__all__ = ["supports", "many"]


def supports(flc: Any) -> bool:
    """Whether :func:`many` reproduces ``flc``'s scalar path: a T1FLC, or a T2FLC with exact type reduction."""
    return type(flc) is T1FLC or (type(flc) is T2FLC and flc.method == "exact")


def many(flc: Any, y_hip: np.ndarray, y_ankle: np.ndarray) -> np.ndarray:
    """``flc(y_hip[b], y_ankle[b])`` for every b, (B,) finite float arrays -> (B,) (the scalar path's numbers)."""
    c = _constants(flc)
    xh = _clip(np.asarray(y_hip, dtype=float), flc._clip_h)
    xa = _clip(np.asarray(y_ankle, dtype=float), flc._clip_a)
    if c["type1"]:
        return _t1(c, xh, xa)
    yl, yr = _t2_interval(c, xh, xa)
    return 0.5 * (yl + yr)


def _constants(flc: Any) -> dict[str, Any]:
    """The controller's scalar-path tables as arrays, made once per controller (it holds no state)."""
    cached = flc.__dict__.get("_exact_batch")
    if cached is not None:
        return cached
    type1 = type(flc) is T1FLC
    groups = flc._groups if type1 else flc._groups_l
    width = max(len(g) for g in groups)
    c: dict[str, Any] = {"type1": type1, "kh": flc._kh, "ka": flc._ka,
                         "index": np.array([g + [flc.n_rules] * (width - len(g)) for g in groups])}
    if type1:
        c.update(mh=np.array(flc._sh)[None, :], ma=np.array(flc._sa)[None, :], gc=np.array(flc._gc_list)[None, :])
    else:
        c.update(sh=[np.array(col)[None, :] for col in zip(*flc._sh)], sa=[np.array(col)[None, :] for col in zip(*flc._sa)],
                 cl=np.array(flc._cl_list), cr_by_left=np.array(flc._cr_by_left),
                 r_desc=np.array(flc._r_desc), cr_desc=np.array(flc._cr_desc))
    flc.__dict__["_exact_batch"] = c
    return c


def _clip(x: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    lo, hi = bounds
    return np.where(x < lo, lo, np.where(x > hi, hi, x))


def _exp(a: np.ndarray) -> np.ndarray:
    """``math.exp`` of every element (the scalar path's exponential, not NumPy's)."""
    return np.fromiter(map(math.exp, a.ravel().tolist()), dtype=float, count=a.size).reshape(a.shape)


def _seq_sums(start: np.ndarray | float, terms: np.ndarray) -> np.ndarray:
    """(B, T + 1) running sums ``start, start + t_0, (start + t_0) + t_1, ...``: the scalar path's
    ``acc += t`` loops and Python's ``sum`` (start 0), left to right (``np.cumsum`` is sequential)."""
    out = np.empty(terms.shape[:-1] + (terms.shape[-1] + 1,))
    out[..., 0] = start
    out[..., 1:] = terms
    return np.cumsum(out, axis=-1, out=out)


def _group_sums(f: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(B, G): each group's firings summed in the group's order (zeros padded at its end)."""
    padded = np.zeros((f.shape[0], f.shape[1] + 1))
    padded[:, :-1] = f
    return _seq_sums(0.0, padded[:, index])[..., -1]


def _t1(c: dict, xh: np.ndarray, xa: np.ndarray) -> np.ndarray:
    def grades(x: np.ndarray, means: np.ndarray, k: float) -> np.ndarray:
        d = x[:, None] - means
        log = (-k * d) * d
        return _exp(log - log.max(axis=1, keepdims=True))

    gh, ga = grades(xh, c["mh"], c["kh"]), grades(xa, c["ma"], c["ka"])
    F = _group_sums((ga[:, :, None] * gh[:, None, :]).reshape(xh.size, -1), c["index"])
    return _seq_sums(0.0, F * c["gc"])[:, -1] / _seq_sums(0.0, F)[:, -1]


def _log_it2(x: np.ndarray, sets: list, k: float) -> tuple[np.ndarray, np.ndarray]:
    """``_log_it2_scalar`` elementwise: (B, n_sets) log upper and lower grades."""
    m1, m2, mid = sets
    xc = x[:, None]
    d1, d2 = xc - m1, xc - m2
    below = xc < m1
    d = np.where(below, d1, d2)
    upper = np.where(below | (xc > m2), (-k * d) * d, 0.0)
    dl = np.where(xc <= mid, d2, d1)
    return upper, (-k * dl) * dl


def _t2_interval(c: dict, xh: np.ndarray, xa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    B = xh.size
    luh, llh = _log_it2(xh, c["sh"], c["kh"])
    lua, lla = _log_it2(xa, c["sa"], c["ka"])
    sh, sa = luh.max(axis=1, keepdims=True), lua.max(axis=1, keepdims=True)
    nh, na = luh.shape[1], lua.shape[1]
    # every shifted grade through one pass of math.exp: hip (upper, lower), then ankle (upper, lower)
    grades = _exp(np.concatenate([luh - sh, llh - sh, lua - sa, lla - sa], axis=1))
    hip = grades[:, :2 * nh].reshape(B, 2, nh)
    ankle = grades[:, 2 * nh:].reshape(B, 2, na)
    # the product t-norm, ankle-major, upper and lower together: (B, 2, na * nh)
    firing = (ankle[:, :, :, None] * hip[:, :, None, :]).reshape(B, 2, na * nh)
    padded = np.zeros((B, 2, na * nh + 1))
    padded[:, :, :-1] = firing
    sums = _seq_sums(0.0, padded[:, :, c["index"]])[..., -1]      # (B, 2, G): FU, FL
    FU, FL = sums[:, 0], sums[:, 1]
    delta = FU - FL
    heads = _seq_sums(0.0, np.stack([FL, FL * c["cl"], FL * c["cr_by_left"]], axis=1))[..., -1]
    den, num_l, num_r = heads[:, 0], heads[:, 1], heads[:, 2]
    # Both end points in one sweep: the right one is the left one mirrored (-c, -num: negation is
    # exact, so -(n + d c) = -n + d (-c) and -(n / d) = (-n) / d bit for bit).
    with np.errstate(divide="ignore", invalid="ignore"):
        y = _sweep(np.concatenate([num_l, -num_r]), np.concatenate([den, den]),
                   np.concatenate([delta, delta[:, c["r_desc"]]]),
                   np.concatenate([np.broadcast_to(c["cl"], (B, c["cl"].size)),
                                   np.broadcast_to(-c["cr_desc"], (B, c["cl"].size))]))
    return y[:B], -y[B:]


def _sweep(num: np.ndarray, den: np.ndarray, delta: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """The left end point's switch sweep, all steps at once, for rows with centroids of their own
    ((R, G), ascending). The scalar loop gives group i its upper firing (num += d_i c_i,
    den += d_i, y = num / den where den > 0) while c_i < y, and stops at the first group where
    that fails. Here: the running sums after every step (the same sequential additions), y after
    every step (carried where den is not positive), and the value at the first stop."""
    nums = _seq_sums(num, delta * centroids)            # (R, G + 1): after 0, 1, ..., G steps
    dens = _seq_sums(den, delta)
    rows = np.arange(num.size)
    ratio = np.where(dens > 0.0, nums / dens, np.nan)
    ratio[:, 0] = np.where(den > 0.0, num / den, math.inf)
    steps = np.arange(nums.shape[1])
    last = np.maximum.accumulate(np.where(dens > 0.0, steps, 0), axis=1)  # the step whose ratio y holds
    y = ratio[rows[:, None], last]
    stop = centroids >= y[:, :-1]                       # checked before step i + 1
    first = np.where(stop.any(axis=1), stop.argmax(axis=1), centroids.shape[1])
    return y[rows, first]
