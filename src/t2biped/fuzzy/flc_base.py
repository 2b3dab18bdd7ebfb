"""The trunk controllers' shared machinery: interval type-2 Mamdani FLC and its type-1 counterpart
(:mod:`~t2biped.fuzzy.t2flc`, :mod:`~t2biped.fuzzy.t1flc`).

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
from t2biped.fuzzy.preset import FuzzyPreset, Variable, load_preset, preset_from_dict
from t2biped.fuzzy.sets import as_real_array

__all__ = ["CLIP_WIDTHS", "CHUNK", "PresetSource"]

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
