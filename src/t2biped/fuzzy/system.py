"""The trunk controllers: interval type-2 Mamdani FLC and its type-1 counterpart.

Rule base (paper eq. 19): IF y_hip is A_j AND y_ankle is A_k THEN y_trunk is
G_(j,k), one rule per cell of the preset's table (35 for the paper).

T2FLC (paper Section 4)
    fuzzifier: singleton inputs, IT2 Gaussian sets with uncertain mean
    (eq. 21-22); inference: product t-norm, so the firing interval of rule
    (j, k) is [lower_j(y_hip) lower_k(y_ankle), upper_j(y_hip) upper_k(y_ankle)]
    (eq. 25); type reduction: centre of sets (eq. 28-30) with each
    consequent's centroid interval [c_l, c_r]; output: the mid-point
    (y_l + y_r) / 2 (eq. 31).
T1FLC (the paper's Table 3 comparison; its design is not given)
    every set replaced by the type-1 Gaussian at its mid mean with the same
    sigma; output: the firing-weighted average of the consequent centroids
    (the mid means, the exact centroids of symmetric Gaussians).

Design choices, each deliberate:

* **Log-space firing, rescaled.**  Memberships are evaluated as logarithms
  and each input's logs are shifted so that its largest *upper* grade is 1
  before exponentiating.  Every rule's firing is then multiplied by the same
  positive factor, which leaves the centre-of-sets result unchanged (it is
  homogeneous of degree 0 in the firings), and the largest upper firing is
  exactly 1.  Hence no underflow to an all-zero rule base and no division
  by zero, for any finite input: far outside the universe the output is
  the exact limit given by the Gaussian tails (the edge rules dominate),
  e.g. y_hip = 10 m gives the output of the UB column alone.
* **Clipping.**  Inputs (including +-inf) are clipped to the universe widened
  by ``CLIP_WIDTHS`` universe widths on each side, only so that
  ``(x - m)^2`` stays finite; for the paper preset every ratio between rules
  has long underflowed there, so clipping does not change any output.
* **NaN** inputs raise :class:`~t2biped.errors.ParameterError` (a
  ``ValueError``).
* **Rules sharing a consequent are merged** before type reduction: rules with
  the same centroid interval receive the same (upper or lower) firing at the
  KM optimum, so summing their firing intervals gives exactly the same
  [y_l, y_r] with 9 "rules" instead of 35.  The groups are sorted by
  centroid once, at construction.
* **Two evaluation paths.**  A scalar call ``flc(0.08, 0.1)`` (Python or
  NumPy numbers, or 0-d arrays) runs a pure Python path (``math.exp`` over the 12 sets, list arithmetic, exact type
  reduction with an early stop that is exact because the candidate values
  decrease until the optimum and increase after it); it beats any NumPy
  formulation on one input, where every NumPy call costs about 1 us.  Array
  inputs run a vectorized path (broadcast, chunks of ``CHUNK`` inputs, one
  matrix product for the group sums, prefix sums for the exact type
  reduction).  Both give the same numbers to rounding (tested).  Measured
  on the paper preset (one core, Python 3.11, NumPy 2.4): scalar path about
  12 us per inference, the vectorized path called on one input about 80 us,
  the vectorized path on 10,000 inputs about 0.5 us per input.
"""

from __future__ import annotations

import math
import operator
import os
from typing import Any, Callable, Literal, Mapping, Union

import numpy as np
from numpy.typing import ArrayLike

from t2biped.errors import ParameterError
from t2biped.fuzzy.centroid import DEFAULT_N_POINTS, DEFAULT_SPAN_SIGMAS, centroid_interval
from t2biped.fuzzy.preset import FuzzyPreset, Variable, load_preset, preset_from_dict
from t2biped.fuzzy.sets import as_real_array
from t2biped.fuzzy.type_reduction import METHODS, _left_right_sorted

__all__ = ["T2FLC", "T1FLC", "CLIP_WIDTHS", "CHUNK"]

CLIP_WIDTHS: float = 1.0e3
"""Inputs are clipped to [lo - w*CLIP_WIDTHS, hi + w*CLIP_WIDTHS], w = hi - lo."""

CHUNK: int = 8192
"""Inputs per chunk on the vectorized path (keeps temporaries in cache)."""

Centroids = Literal["km", "means"]
PresetSource = Union[str, os.PathLike, Mapping[str, Any], FuzzyPreset]

_SCALAR_TYPES = (float, int, np.float64, np.float32, np.int64, np.int32)


def _scalars(x: Any, y: Any) -> bool:
    """True when both inputs are single real numbers (Python, NumPy or 0-d arrays).

    Decides the fast scalar path; a 0-d array (e.g. ``np.asarray(0.1)``) counts
    as a scalar so that callers who wrap inputs in ``np.asarray`` keep it.
    """
    tx, ty = type(x), type(y)
    if tx in _SCALAR_TYPES and ty in _SCALAR_TYPES:
        return True
    return (
        (tx in _SCALAR_TYPES or (tx is np.ndarray and x.ndim == 0 and x.dtype.kind in "fiu"))
        and (ty in _SCALAR_TYPES or (ty is np.ndarray and y.ndim == 0 and y.dtype.kind in "fiu"))
    )

_exp = math.exp
_INF = math.inf


def _set_params(var: Variable, type1: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(m1, m2, mid, 1/(2 sigma^2)) of a variable's sets as (n_sets, 1) columns.

    For a type-1 controller m1 = m2 = mid: eq. 21-22 then reduce to the
    Gaussian at the mid mean.
    """
    m1 = np.array([s[1] for s in var.sets])[:, None]
    m2 = np.array([s[2] for s in var.sets])[:, None]
    mid = 0.5 * (m1 + m2)
    if type1:
        m1 = m2 = mid
    return m1, m2, mid, 0.5 / (var.sigma * var.sigma)


def _log_it2_batch(
    x: np.ndarray, m1: np.ndarray, m2: np.ndarray, mid: np.ndarray, k: float
) -> tuple[np.ndarray, np.ndarray]:
    """Log upper (eq. 21) and log lower (eq. 22) grades, shape (n_sets, n).

    Sets first (``m1``, ``m2``, ``mid`` are columns of shape (n_sets, 1)),
    matching the rules-first layout of the type-reduction kernels.
    """
    xc = x[None, :]
    d1 = xc - m1
    d2 = xc - m2
    below = np.minimum(d1, 0.0)
    above = np.maximum(d2, 0.0)
    lu = -k * (below * below + above * above)
    dl = np.where(xc <= mid, d2, d1)
    ll = -k * (dl * dl)
    return lu, ll


def _log_it2_scalar(
    x: float, sets: tuple[tuple[float, float, float], ...], k: float
) -> tuple[list[float], list[float]]:
    """Scalar version of :func:`_log_it2_batch` (lists over the sets)."""
    lu: list[float] = []
    ll: list[float] = []
    for m1, m2, mid in sets:
        if x < m1:
            d = x - m1
            lu.append(-k * d * d)
        elif x > m2:
            d = x - m2
            lu.append(-k * d * d)
        else:
            lu.append(0.0)
        d = x - m2 if x <= mid else x - m1
        ll.append(-k * d * d)
    return lu, ll


def _group_getters(groups: list[list[int]], pad: int) -> tuple[Callable[[list[float]], Any], ...]:
    """``itemgetter`` per group over a firing list padded with one 0.0 at ``pad``.

    ``itemgetter`` of a single index returns a scalar, not a tuple, so
    single-rule groups also fetch the padding zero and ``sum`` works
    uniformly (C-level sums, no Python loop per rule).
    """
    return tuple(operator.itemgetter(*(g if len(g) > 1 else g + [pad])) for g in groups)


class _TwoInputFLC:
    """Shared machinery: preset, rule indexing, input checking and clipping."""

    _type1: bool = False

    def __init__(self, preset: PresetSource = "paper") -> None:
        p = load_preset(preset)
        self.preset: FuzzyPreset = p
        hip, ankle, trunk = p.hip, p.ankle, p.trunk
        self._nh = len(hip.sets)
        self._na = len(ankle.sets)
        out_index = {lab: i for i, lab in enumerate(trunk.labels)}
        # Rule r = k * n_hip + j (ankle-major, like the rows of Table 2).
        self._rule_out = np.array([out_index[lab] for row in p.rules for lab in row], dtype=np.intp)
        self._rule_hip = np.tile(np.arange(self._nh), self._na)
        self._rule_ankle = np.repeat(np.arange(self._na), self._nh)
        self._h = _set_params(hip, self._type1)
        self._a = _set_params(ankle, self._type1)
        self._clip_h = self._clip_bounds(hip)
        self._clip_a = self._clip_bounds(ankle)

    # -- construction ----------------------------------------------------
    @classmethod
    def from_preset(cls, source: PresetSource = "paper", **options: Any):
        """Build from a shipped preset name (``"paper"``), a .toml/.json path or a dict."""
        return cls(source, **options)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], **options: Any):
        """Build from a preset given as a dict (see :mod:`t2biped.fuzzy.preset`)."""
        return cls(preset_from_dict(data), **options)

    # -- introspection -----------------------------------------------------
    @property
    def n_rules(self) -> int:
        """Number of rules M (cells of the table)."""
        return int(self._rule_out.size)

    @property
    def rules(self) -> list[tuple[str, str, str]]:
        """``(hip, ankle, trunk)`` labels of every rule, in rule-axis order.

        Derived from the index arrays the controller computes with, so it
        shows what the code uses, not a copy of the preset.
        """
        hl, al, tl = self.preset.hip.labels, self.preset.ankle.labels, self.preset.trunk.labels
        return [
            (hl[j], al[k], tl[o])
            for j, k, o in zip(self._rule_hip, self._rule_ankle, self._rule_out)
        ]

    @property
    def rule_table(self) -> dict[str, tuple[str, ...]]:
        """``{ankle label: trunk label per hip set}`` rebuilt from the index arrays."""
        table: dict[str, list[str]] = {a: [""] * self._nh for a in self.preset.ankle.labels}
        for h, a, t in self.rules:
            table[a][self.preset.hip.labels.index(h)] = t
        return {a: tuple(row) for a, row in table.items()}

    # -- inputs ------------------------------------------------------------
    @staticmethod
    def _clip_bounds(var: Variable) -> tuple[float, float]:
        lo, hi = var.universe
        w = hi - lo
        return lo - CLIP_WIDTHS * w, hi + CLIP_WIDTHS * w

    def _batch_inputs(self, y_hip: ArrayLike, y_ankle: ArrayLike) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
        xh = as_real_array(y_hip, "y_hip")
        xa = as_real_array(y_ankle, "y_ankle")
        try:
            shape = np.broadcast_shapes(xh.shape, xa.shape)
        except ValueError as exc:
            raise ParameterError(
                f"y_hip {xh.shape} and y_ankle {xa.shape} do not broadcast"
            ) from exc
        xh = np.clip(np.broadcast_to(xh, shape).ravel(), *self._clip_h)
        xa = np.clip(np.broadcast_to(xa, shape).ravel(), *self._clip_a)
        return xh, xa, shape

    def _scalar_inputs(self, y_hip: float, y_ankle: float) -> tuple[float, float]:
        xh = float(y_hip)
        xa = float(y_ankle)
        if xh != xh:
            raise ParameterError("y_hip is NaN")
        if xa != xa:
            raise ParameterError("y_ankle is NaN")
        lo, hi = self._clip_h
        xh = lo if xh < lo else (hi if xh > hi else xh)
        lo, hi = self._clip_a
        xa = lo if xa < lo else (hi if xa > hi else xa)
        return xh, xa

    def _scaled_batch(self, xh: np.ndarray, xa: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Upper/lower grades of both inputs, each input rescaled so its max upper is 1."""
        luh, llh = _log_it2_batch(xh, *self._h)
        lua, lla = _log_it2_batch(xa, *self._a)
        sh = luh.max(axis=0)
        sa = lua.max(axis=0)
        return np.exp(luh - sh), np.exp(llh - sh), np.exp(lua - sa), np.exp(lla - sa)

    def _cells(self, gh: np.ndarray, ga: np.ndarray) -> np.ndarray:
        """Product t-norm over the table: (M, n) from (n_hip, n) and (n_ankle, n).

        Rule r = k * n_hip + j (ankle-major, like the rows of Table 2).
        """
        n = gh.shape[1]
        return (ga[:, None, :] * gh[None, :, :]).reshape(self._na * self._nh, n)

    def _chunks(self, n: int):
        for s in range(0, n, CHUNK):
            yield slice(s, min(n, s + CHUNK))


class T2FLC(_TwoInputFLC):
    """Interval type-2 Mamdani trunk controller (paper Section 4).

    Parameters
    ----------
    preset:
        Shipped preset name (``"paper"``), path to a .toml/.json preset, a
        dict with the preset schema, or a :class:`FuzzyPreset`.
    centroids:
        ``"km"`` (default): each consequent's centroid interval computed by
        exact KM on a fine grid (:func:`centroid_interval`, cached);
        ``"means"``: the common simplification ``[c_l, c_r] = [m1, m2]``
        (slightly narrower than the true centroid: for the paper's trunk
        sets by 1.3e-7 m on each side).
    method:
        Type-reduction algorithm, ``"exact"`` (default), ``"km"`` or
        ``"ekm"``; all give the same output to rounding.
    centroid_points, centroid_span_sigmas:
        Grid of the ``"km"`` centroids (see :mod:`t2biped.fuzzy.centroid`).

    Calling ``flc(y_hip, y_ankle)`` returns y_trunk (a float for scalar
    inputs, including 0-d arrays, which take the fast scalar path; else an
    array of the inputs' broadcast shape).
    """

    def __init__(
        self,
        preset: PresetSource = "paper",
        centroids: Centroids = "km",
        method: str = "exact",
        centroid_points: int = DEFAULT_N_POINTS,
        centroid_span_sigmas: float = DEFAULT_SPAN_SIGMAS,
    ) -> None:
        super().__init__(preset)
        if centroids not in ("km", "means"):
            raise ParameterError(f"centroids must be 'km' or 'means', got {centroids!r}")
        if method not in METHODS:
            raise ParameterError(f"method must be one of {METHODS}, got {method!r}")
        self.centroids = centroids
        self.method = method
        trunk = self.preset.trunk
        if centroids == "km":
            cint = [centroid_interval(s, centroid_points, centroid_span_sigmas) for s in trunk.it2_sets()]
        else:
            cint = [(m1, m2) for _, m1, m2 in trunk.sets]
        #: {output label: (c_l, c_r)} for every output set.
        self.consequent_intervals: dict[str, tuple[float, float]] = dict(zip(trunk.labels, cint))
        c_all = np.array(cint)
        self._rule_cl = c_all[self._rule_out, 0]
        self._rule_cr = c_all[self._rule_out, 1]

        # Groups of rules with the same consequent (exact merge, see module doc).
        used = sorted(set(self._rule_out.tolist()))
        members = [[r for r in range(self.n_rules) if self._rule_out[r] == o] for o in used]
        gcl = c_all[used, 0]
        gcr = c_all[used, 1]
        ordl = np.argsort(gcl, kind="stable")
        ordr = np.argsort(gcr, kind="stable")
        g = np.zeros((self.n_rules, len(used)))
        for col, rs in enumerate(members):
            g[rs, col] = 1.0
        # (groups, M) summing matrices, rows in ascending c_l / c_r order.
        self._gmat_l = np.ascontiguousarray(g[:, ordl].T)
        self._gmat_r = np.ascontiguousarray(g[:, ordr].T)
        self._same_order = bool(np.array_equal(ordl, ordr))
        self._gcl = gcl[ordl][:, None]
        self._gcr = gcr[ordr][:, None]

        # Scalar path data: plain Python tuples.
        m1h, m2h, midh, kh = self._h
        m1a, m2a, mida, ka = self._a
        self._sh = tuple(zip(m1h.ravel().tolist(), m2h.ravel().tolist(), midh.ravel().tolist()))
        self._sa = tuple(zip(m1a.ravel().tolist(), m2a.ravel().tolist(), mida.ravel().tolist()))
        self._kh = float(kh)
        self._ka = float(ka)
        pad = self.n_rules
        self._get_l = _group_getters([members[i] for i in ordl], pad)
        self._cl_list = gcl[ordl].tolist()
        # Right end point: groups in descending c_r, expressed as positions
        # in the left-ordered group list (so one set of group sums serves both).
        pos_in_left = {int(o): p for p, o in enumerate(ordl)}
        self._r_desc = [pos_in_left[int(o)] for o in ordr[::-1]]
        self._cr_desc = gcr[ordr[::-1]].tolist()
        self._cr_by_left = gcr[ordl].tolist()

    # -- evaluation ----------------------------------------------------------
    def __call__(self, y_hip: ArrayLike, y_ankle: ArrayLike) -> np.ndarray | float:
        """Crisp trunk position ``(y_l + y_r) / 2`` (eq. 31)."""
        if self.method == "exact" and _scalars(y_hip, y_ankle):
            yl, yr = self._interval_scalar(*self._scalar_inputs(y_hip, y_ankle))
            return 0.5 * (yl + yr)
        yl, yr = self.interval(y_hip, y_ankle)
        return (0.5 * (np.asarray(yl) + np.asarray(yr)))[()]

    def interval(self, y_hip: ArrayLike, y_ankle: ArrayLike) -> tuple[np.ndarray | float, np.ndarray | float]:
        """Type-reduced interval ``(y_l, y_r)`` (eq. 29-30), inputs' broadcast shape."""
        if self.method == "exact" and _scalars(y_hip, y_ankle):
            return self._interval_scalar(*self._scalar_inputs(y_hip, y_ankle))
        xh, xa, shape = self._batch_inputs(y_hip, y_ankle)
        yl = np.empty(xh.size)
        yr = np.empty(xh.size)
        for sl in self._chunks(xh.size):
            yl[sl], yr[sl] = self._interval_batch(xh[sl], xa[sl])
        return yl.reshape(shape)[()], yr.reshape(shape)[()]

    def firing(
        self, y_hip: ArrayLike, y_ankle: ArrayLike, scaled: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Firing intervals ``(f_lower, f_upper)``, shape (*broadcast, M) (eq. 25).

        ``scaled=False``: the true product of the membership grades (which
        underflows to 0 far outside the universe).  ``scaled=True``: the
        same divided by the largest upper grade of each input, what the type
        reducer is fed (largest upper firing exactly 1).
        """
        xh, xa, shape = self._batch_inputs(y_hip, y_ankle)
        if scaled:
            uh, lh, ua, la = self._scaled_batch(xh, xa)
        else:
            luh, llh = _log_it2_batch(xh, *self._h)
            lua, lla = _log_it2_batch(xa, *self._a)
            uh, lh, ua, la = np.exp(luh), np.exp(llh), np.exp(lua), np.exp(lla)
        fl = self._cells(lh, la).T.reshape(*shape, self.n_rules)
        fu = self._cells(uh, ua).T.reshape(*shape, self.n_rules)
        return fl, fu

    @property
    def rule_centroids(self) -> tuple[np.ndarray, np.ndarray]:
        """``(c_l, c_r)`` of every rule's consequent, shape (M,) each."""
        return self._rule_cl.copy(), self._rule_cr.copy()

    # -- internals -----------------------------------------------------------
    def _interval_batch(self, xh: np.ndarray, xa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        uh, lh, ua, la = self._scaled_batch(xh, xa)
        fu = self._cells(uh, ua)
        fl = self._cells(lh, la)
        fu_l = self._gmat_l @ fu
        fl_l = self._gmat_l @ fl
        if self._same_order:
            fu_r, fl_r = fu_l, fl_l
        else:
            fu_r = self._gmat_r @ fu
            fl_r = self._gmat_r @ fl
        return _left_right_sorted(fl_l, fu_l, self._gcl, fl_r, fu_r, self._gcr, self.method)

    def _interval_scalar(self, xh: float, xa: float) -> tuple[float, float]:
        exp = _exp
        luh, llh = _log_it2_scalar(xh, self._sh, self._kh)
        lua, lla = _log_it2_scalar(xa, self._sa, self._ka)
        sh = max(luh)
        sa = max(lua)
        uh = [exp(v - sh) for v in luh]
        lh = [exp(v - sh) for v in llh]
        ua = [exp(v - sa) for v in lua]
        la = [exp(v - sa) for v in lla]
        # Product t-norm over the table, ankle-major (rule r = k * n_hip + j),
        # plus one padding zero for the single-rule groups (_group_getters).
        fu = [a * h for a in ua for h in uh]
        fu.append(0.0)
        fl = [a * h for a in la for h in lh]
        fl.append(0.0)
        FU = [sum(g(fu)) for g in self._get_l]
        FL = [sum(g(fl)) for g in self._get_l]
        cl = self._cl_list
        # Start from the all-lower vertex, shared by both end points.
        den = sum(FL)
        num_l = 0.0
        num_r = 0.0
        for f, c_l, c_r in zip(FL, cl, self._cr_by_left):
            num_l += f * c_l
            num_r += f * c_r
        # y_l: give the upper firing to groups in ascending c_l while that
        # lowers the ratio (c < current value); then stop (exact, see doc).
        yl = num_l / den if den > 0.0 else _INF
        n_, d_ = num_l, den
        for i, c in enumerate(cl):
            if c >= yl:
                break
            d = FU[i] - FL[i]
            n_ += d * c
            d_ += d
            if d_ > 0.0:
                yl = n_ / d_
        # y_r: the mirror image, groups in descending c_r.
        yr = num_r / den if den > 0.0 else -_INF
        n_, d_ = num_r, den
        for i, c in zip(self._r_desc, self._cr_desc):
            if c <= yr:
                break
            d = FU[i] - FL[i]
            n_ += d * c
            d_ += d
            if d_ > 0.0:
                yr = n_ / d_
        return yl, yr


class T1FLC(_TwoInputFLC):
    """Type-1 counterpart of :class:`T2FLC` (the paper's T1FLC of Table 3).

    Every IT2 set is replaced by the type-1 Gaussian at its mid mean
    ``(m1 + m2) / 2`` with the same sigma; product t-norm; output
    ``sum_i f_i c_i / sum_i f_i`` with ``c_i`` the mid mean of rule i's
    consequent (the centroid of a symmetric Gaussian).  Same preset schema,
    same log-space rescaling and input handling as :class:`T2FLC`.
    """

    _type1 = True

    def __init__(self, preset: PresetSource = "paper") -> None:
        super().__init__(preset)
        mids = np.array([0.5 * (m1 + m2) for _, m1, m2 in self.preset.trunk.sets])
        #: {output label: centroid} for every output set.
        self.consequent_centroids: dict[str, float] = dict(zip(self.preset.trunk.labels, mids.tolist()))
        self._rule_c = mids[self._rule_out]
        used = sorted(set(self._rule_out.tolist()))
        members = [[r for r in range(self.n_rules) if self._rule_out[r] == o] for o in used]
        g = np.zeros((self.n_rules, len(used)))
        for col, rs in enumerate(members):
            g[rs, col] = 1.0
        self._gmat = np.ascontiguousarray(g.T)
        self._gc = mids[used]
        self._gc_list = self._gc.tolist()
        self._sh = tuple(self._h[2].ravel().tolist())
        self._sa = tuple(self._a[2].ravel().tolist())
        self._kh = float(self._h[3])
        self._ka = float(self._a[3])
        self._get = _group_getters(members, self.n_rules)

    def __call__(self, y_hip: ArrayLike, y_ankle: ArrayLike) -> np.ndarray | float:
        """Crisp trunk position, the firing-weighted average of the consequent centroids."""
        if _scalars(y_hip, y_ankle):
            return self._scalar(*self._scalar_inputs(y_hip, y_ankle))
        xh, xa, shape = self._batch_inputs(y_hip, y_ankle)
        y = np.empty(xh.size)
        for sl in self._chunks(xh.size):
            f = self._gmat @ self._cells(*self._scaled_t1(xh[sl], xa[sl]))
            # The largest firing is exactly 1, so the denominator is >= 1.
            y[sl] = (self._gc @ f) / f.sum(axis=0)
        return y.reshape(shape)[()]

    def firing(self, y_hip: ArrayLike, y_ankle: ArrayLike, scaled: bool = False) -> np.ndarray:
        """Firing strengths, shape (*broadcast, M); ``scaled`` as in :meth:`T2FLC.firing`."""
        xh, xa, shape = self._batch_inputs(y_hip, y_ankle)
        if scaled:
            gh, ga = self._scaled_t1(xh, xa)
        else:
            gh = np.exp(_log_it2_batch(xh, *self._h)[0])
            ga = np.exp(_log_it2_batch(xa, *self._a)[0])
        return self._cells(gh, ga).T.reshape(*shape, self.n_rules)

    @property
    def rule_centroids(self) -> np.ndarray:
        """Centroid of every rule's consequent, shape (M,)."""
        return self._rule_c.copy()

    def _scaled_t1(self, xh: np.ndarray, xa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # m1 = m2 = mid for the type-1 sets, so the "upper" log is the
        # Gaussian's log; the lower is identical and not needed.
        lh = _log_it2_batch(xh, *self._h)[0]
        la = _log_it2_batch(xa, *self._a)[0]
        return np.exp(lh - lh.max(axis=0)), np.exp(la - la.max(axis=0))

    def _scalar(self, xh: float, xa: float) -> float:
        exp = _exp
        kh, ka = self._kh, self._ka
        lh = [-kh * (xh - m) * (xh - m) for m in self._sh]
        la = [-ka * (xa - m) * (xa - m) for m in self._sa]
        sh = max(lh)
        sa = max(la)
        gh = [exp(v - sh) for v in lh]
        ga = [exp(v - sa) for v in la]
        f = [a * h for a in ga for h in gh]
        f.append(0.0)
        F = [sum(g(f)) for g in self._get]
        num = 0.0
        for w, c in zip(F, self._gc_list):
            num += w * c
        return num / sum(F)
