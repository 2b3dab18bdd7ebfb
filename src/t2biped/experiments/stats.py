"""Mean and confidence interval over Monte Carlo runs.

``mean +/- t_{(1+level)/2, n-1} s / sqrt(n)`` with ``s`` the sample standard
deviation (``ddof=1``) and ``t`` Student's quantile (``scipy.stats.t``).
With one value there is no interval (NaN bounds); with none, everything is
NaN. Identical values (a noise-free, deterministic configuration) give an
interval of zero width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

__all__ = ["MeanCI", "mean_ci"]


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
    from scipy.stats import t

    std = float(x.std(ddof=1))
    half = float(t.ppf(0.5 + level / 2.0, n - 1)) * std / math.sqrt(n)
    return MeanCI(n, mean, std, mean - half, mean + half, level)
