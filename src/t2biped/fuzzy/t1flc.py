"""The type-1 counterpart of the trunk controller (the paper's Table 3 comparison); see
:mod:`t2biped.fuzzy.flc_base`."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from t2biped.fuzzy.flc_base import PresetSource, _exp, _group_getters, _log_it2_batch, _scalars, _TwoInputFLC

__all__ = ["T1FLC"]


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
        self._groups = members  # rule indices per consequent group (t2biped.fuzzy.exact_batch)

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
