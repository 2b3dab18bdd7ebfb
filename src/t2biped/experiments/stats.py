"""Mean and confidence interval over Monte Carlo runs.

``mean +/- t_{(1+level)/2, n-1} s / sqrt(n)`` with ``s`` the sample standard
deviation (``ddof=1``) and ``t`` Student's quantile (``scipy.special.stdtrit``, what
``scipy.stats.t.ppf`` evaluates; ``scipy.stats`` itself costs 0.6 s to import).
With one value there is no interval (NaN bounds); with none, everything is
NaN. Identical values (a noise-free, deterministic configuration) give an
interval of zero width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

__all__ = ["MeanCI", "mean_ci", "RateCI", "rate_ci"]


@dataclass(frozen=True)
class MeanCI:
    n: int
    mean: float
    std: float
    low: float
    high: float
    level: float = 0.95

    @property
    def half_width(self) -> float:
        return (self.high - self.low) / 2.0


def mean_ci(values: Iterable[float], level: float = 0.95) -> MeanCI:
    """Mean, sample std and the ``level`` t-interval of ``values``."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"confidence level must be in (0, 1), got {level!r}")
    x = np.asarray(list(values), dtype=float)
    n = int(x.size)
    if n == 0:
        nan = math.nan
        return MeanCI(0, nan, nan, nan, nan, level)
    mean = float(x.mean())
    if n == 1:
        return MeanCI(1, mean, math.nan, math.nan, math.nan, level)
    from scipy.special import stdtrit  # scipy.stats.t.ppf's own kernel: the same numbers

    std = float(x.std(ddof=1))
    half = float(stdtrit(n - 1, 0.5 + level / 2.0)) * std / math.sqrt(n)
    return MeanCI(n, mean, std, mean - half, mean + half, level)


@dataclass(frozen=True)
class RateCI:
    """A proportion k/n with its Wilson score interval."""

    k: int
    n: int
    rate: float
    low: float
    high: float
    level: float = 0.95


def rate_ci(k: int, n: int, level: float = 0.95) -> RateCI:
    """Proportion k/n and its Wilson score ``level`` interval (NaN for n = 0).

    Wilson's interval, unlike the normal approximation, stays inside [0, 1]
    and has a sensible width at k = 0 or k = n (0/20 gives [0, 0.161]):
    centre (k + z^2/2) / (n + z^2), half-width z sqrt(k(n-k)/n + z^2/4) / (n + z^2).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"confidence level must be in (0, 1), got {level!r}")
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return RateCI(0, 0, math.nan, math.nan, math.nan, level)
    from scipy.special import ndtri  # scipy.stats.norm.ppf's own kernel: the same numbers

    z = float(ndtri(0.5 + level / 2.0))
    centre = (k + z * z / 2.0) / (n + z * z)
    half = z * math.sqrt(k * (n - k) / n + z * z / 4.0) / (n + z * z)
    return RateCI(k, n, k / n, max(0.0, centre - half), min(1.0, centre + half), level)
