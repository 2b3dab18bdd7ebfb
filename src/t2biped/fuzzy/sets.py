"""Fuzzy sets of the trunk controller: Gaussian type-1 and interval type-2.

The paper (Wang et al. 2013, Section 4A) uses Gaussian primary membership
functions with a fixed standard deviation ``sigma`` and an uncertain mean
``m`` in ``[m1, m2]``.  With the Gaussian

    N(m, sigma; x) = exp(-(x - m)^2 / (2 sigma^2))

the footprint of uncertainty is bounded by (paper eq. 21 and 22)

    upper(x) = N(m1, sigma; x)  for x < m1
             = 1                for m1 <= x <= m2                   (eq. 21)
             = N(m2, sigma; x)  for x > m2

    lower(x) = N(m2, sigma; x)  for x <= (m1 + m2) / 2
             = N(m1, sigma; x)  for x >  (m1 + m2) / 2              (eq. 22)

Every function here is vectorized over ``x`` (any shape, SI units: metres
for the biped, but nothing here depends on the unit).  The ``log_*``
variants return the natural logarithm of the membership grade; they never
underflow and are what the controllers use, so that an input far outside
the universe still has well-defined *relative* firing strengths.

NaN inputs raise :class:`~t2biped.errors.ParameterError` (a ``ValueError``)
rather than propagating silently: a NaN reaching a controller is always a
bug upstream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from t2biped.errors import ParameterError

__all__ = ["GaussianSet", "IT2GaussianUncertMean", "as_real_array"]


def as_real_array(x: ArrayLike, name: str) -> np.ndarray:
    """Return ``x`` as a float64 array; raise if it cannot be or holds NaN.

    ``name`` is the argument name used in the error message.  Infinite values
    are allowed (they are limits the callers define); NaN is not.
    """
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be real numbers, got {x!r}") from exc
    if np.isnan(arr).any():
        n = int(np.isnan(arr).sum())
        raise ParameterError(f"{name} contains NaN ({n} of {arr.size} values)")
    return arr


def _check_finite(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {v!r}")
    return v


@dataclass(frozen=True)
class GaussianSet:
    """Type-1 Gaussian set ``N(mean, sigma; x) = exp(-(x - mean)^2 / (2 sigma^2))``.

    Parameters
    ----------
    mean:
        Centre of the set (same unit as ``x``).
    sigma:
        Standard deviation, strictly positive (same unit as ``x``).
    """

    mean: float
    sigma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _check_finite(self.mean, "mean"))
        s = _check_finite(self.sigma, "sigma")
        if s <= 0.0:
            raise ParameterError(f"sigma must be > 0, got {s!r}")
        object.__setattr__(self, "sigma", s)

    @property
    def inv_two_sigma2(self) -> float:
        """``1 / (2 sigma^2)``, the curvature of the log-membership."""
        return 0.5 / (self.sigma * self.sigma)

    def log_membership(self, x: ArrayLike) -> np.ndarray:
        """``log N(mean, sigma; x) = -(x - mean)^2 / (2 sigma^2)`` (never underflows)."""
        xa = as_real_array(x, "x")
        d = xa - self.mean
        return (-self.inv_two_sigma2 * (d * d))[()]

    def membership(self, x: ArrayLike) -> np.ndarray:
        """Membership grade in [0, 1], same shape as ``x``."""
        return np.exp(self.log_membership(x))[()]

    __call__ = membership

    @property
    def centroid(self) -> float:
        """Centroid of the set over the real line: the mean (the set is symmetric)."""
        return self.mean


@dataclass(frozen=True)
class IT2GaussianUncertMean:
    """Interval type-2 Gaussian set with uncertain mean ``m in [m1, m2]``.

    Parameters
    ----------
    m1, m2:
        Bounds of the uncertain mean, ``m1 <= m2`` (``m1 == m2`` gives a
        type-1 set written as a degenerate IT2 set).
    sigma:
        Fixed standard deviation, strictly positive.

    The upper and lower membership functions are exactly the paper's
    eq. 21 and eq. 22 (see the module docstring).  At ``x == (m1 + m2)/2``
    both branches of eq. 22 agree, so the lower MF is continuous; the
    upper MF is continuously differentiable.
    """

    m1: float
    m2: float
    sigma: float

    def __post_init__(self) -> None:
        m1 = _check_finite(self.m1, "m1")
        m2 = _check_finite(self.m2, "m2")
        if m1 > m2:
            raise ParameterError(f"m1 must be <= m2, got m1={m1!r} > m2={m2!r}")
        s = _check_finite(self.sigma, "sigma")
        if s <= 0.0:
            raise ParameterError(f"sigma must be > 0, got {s!r}")
        object.__setattr__(self, "m1", m1)
        object.__setattr__(self, "m2", m2)
        object.__setattr__(self, "sigma", s)

    @property
    def mid(self) -> float:
        """Mid mean ``(m1 + m2) / 2``: the switching point of eq. 22."""
        return 0.5 * (self.m1 + self.m2)

    @property
    def inv_two_sigma2(self) -> float:
        """``1 / (2 sigma^2)``."""
        return 0.5 / (self.sigma * self.sigma)

    def type1(self) -> GaussianSet:
        """The type-1 counterpart: mid mean, same sigma (used by the T1FLC)."""
        return GaussianSet(self.mid, self.sigma)

    def log_upper(self, x: ArrayLike) -> np.ndarray:
        """Natural log of the upper MF (eq. 21): ``-(dist to [m1, m2])^2 / (2 sigma^2)``.

        Written as ``min(x - m1, 0)^2 + max(x - m2, 0)^2`` because exactly one
        of the two terms is non-zero outside ``[m1, m2]`` and both vanish on
        the plateau, which is eq. 21 without branches.
        """
        xa = as_real_array(x, "x")
        below = np.minimum(xa - self.m1, 0.0)
        above = np.maximum(xa - self.m2, 0.0)
        return (-self.inv_two_sigma2 * (below * below + above * above))[()]

    def log_lower(self, x: ArrayLike) -> np.ndarray:
        """Natural log of the lower MF (eq. 22): the Gaussian of the *farther* mean."""
        xa = as_real_array(x, "x")
        d = np.where(xa <= self.mid, xa - self.m2, xa - self.m1)
        return (-self.inv_two_sigma2 * (d * d))[()]

    def upper(self, x: ArrayLike) -> np.ndarray:
        """Upper membership grade (eq. 21), in (0, 1], same shape as ``x``."""
        return np.exp(self.log_upper(x))[()]

    def lower(self, x: ArrayLike) -> np.ndarray:
        """Lower membership grade (eq. 22), in [0, 1], same shape as ``x``."""
        return np.exp(self.log_lower(x))[()]

    def support(self, span_sigmas: float) -> tuple[float, float]:
        """Interval ``[m1 - span*sigma, m2 + span*sigma]`` holding the set's mass.

        Outside it the upper MF is below ``exp(-span^2 / 2)``; used to choose
        the discretization grid of the centroid.
        """
        return (self.m1 - span_sigmas * self.sigma, self.m2 + span_sigmas * self.sigma)
