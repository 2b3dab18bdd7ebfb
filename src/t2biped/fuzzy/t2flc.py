"""The interval type-2 Mamdani trunk controller of the paper (Section 4); see
:mod:`t2biped.fuzzy.flc_base` for the rule base, the fuzzifier and the two evaluation paths."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from t2biped.errors import ParameterError
from t2biped.fuzzy.centroid import DEFAULT_N_POINTS, DEFAULT_SPAN_SIGMAS, centroid_interval
from t2biped.fuzzy.flc_base import (_INF, Centroids, PresetSource, _exp, _group_getters, _log_it2_batch,
                                    _log_it2_scalar, _scalars, _TwoInputFLC)
from t2biped.fuzzy.type_reduction import METHODS, _left_right_sorted

__all__ = ["T2FLC"]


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
        self._groups_l = [members[i] for i in ordl]  # the same groups as index lists (fuzzy.exact_batch)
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
