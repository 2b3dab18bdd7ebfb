"""Centroid interval ``[c_l, c_r]`` of an interval type-2 consequent set.

Centre-of-sets type reduction (paper eq. 28) needs, for every consequent
set G, the centroid of G: the interval of the centroids of all the type-1
sets embedded in its footprint of uncertainty,

    c_l = min  int x mu(x) dx / int mu(x) dx,   lower(x) <= mu(x) <= upper(x)
    c_r = max  (same)

This is itself a Karnik-Mendel problem with the points of the output
universe as "rules": on a grid x_1 < ... < x_N, firing interval
``[lower(x_k), upper(x_k)]`` and centroid ``x_k``.  We solve it with the
exact switch-point method of :mod:`t2biped.fuzzy.type_reduction` on a fine
uniform grid spanning ``[m1 - span*sigma, m2 + span*sigma]``, once per set
(cached per set shape), never per inference (pyit2fls recomputes all of them on every
call).

Accuracy: the grid is symmetric about the mid mean, so ``c_l + c_r = m1 + m2``
holds to rounding, as it does for the continuous set.  With the defaults
(``span_sigmas = 10``: the upper MF is below exp(-50) ~ 2e-22 beyond the
grid; 100001 points) the end points of the paper's sets agree with the
continuous centroid (computed in closed form with erf and a root finder in
the tests) to about 5e-11 sigma; the error is second order in the grid
step (x10 points, /100 error), and grows with the width m2 - m1 relative
to sigma (about 3e-8 sigma for m2 - m1 = 8 sigma).  The cost, about 15 ms
per distinct (m2 - m1, sigma), is paid once per process.

The simplification ``c = [m1, m2]`` (the interval of means, which is the
centroid only of the *embedded Gaussians*, not of the whole footprint) is
offered by the controllers as ``centroids="means"``; the true centroid
interval is strictly wider than ``[m1, m2]`` whenever ``m1 < m2``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from t2biped.errors import ParameterError
from t2biped.fuzzy.sets import IT2GaussianUncertMean
from t2biped.fuzzy.type_reduction import km_cos

__all__ = ["centroid_interval", "DEFAULT_N_POINTS", "DEFAULT_SPAN_SIGMAS"]

DEFAULT_N_POINTS: int = 100001
"""Grid points of the centroid discretization (odd: the mid mean is a node)."""

DEFAULT_SPAN_SIGMAS: float = 10.0
"""Half-width of the grid beyond [m1, m2], in units of sigma."""


@lru_cache(maxsize=1024)
def _centroid_offsets(
    half_width: float, sigma: float, n_points: int, span_sigmas: float
) -> tuple[float, float]:
    """Centroid of the set centred at 0 with means [-half_width, half_width].

    The centroid is translation-equivariant, so caching on the width (not
    the position) lets every consequent set of equal width and sigma (all
    nine trunk sets of the paper) share one computation.
    """
    s = IT2GaussianUncertMean(-half_width, half_width, sigma)
    half = half_width + span_sigmas * sigma
    # An exactly mirror-symmetric grid (negative half = -positive half) so
    # that the computed interval is symmetric like the set itself.
    pos = half * np.linspace(0.0, 1.0, n_points // 2 + 1)[1:]
    x = np.concatenate((-pos[::-1], [0.0], pos))
    yl, yr = km_cos(s.lower(x), s.upper(x), x, x, method="exact")
    return float(yl), float(yr)


def centroid_interval(
    s: IT2GaussianUncertMean,
    n_points: int = DEFAULT_N_POINTS,
    span_sigmas: float = DEFAULT_SPAN_SIGMAS,
) -> tuple[float, float]:
    """Centroid interval ``(c_l, c_r)`` of an IT2 Gaussian with uncertain mean.

    Parameters
    ----------
    s:
        The set.
    n_points:
        Number of grid points, odd and >= 3.
    span_sigmas:
        The grid covers ``[m1 - span*sigma, m2 + span*sigma]`` (> 0).

    Returns
    -------
    (c_l, c_r):
        In the unit of the set's universe; ``c_l <= m1 <= m2 <= c_r``.

    Results are cached on ``(m2 - m1, sigma)`` and the grid settings (the
    centroid moves with the set), so a controller pays for each distinct
    set shape once per process.
    """
    if not isinstance(s, IT2GaussianUncertMean):
        raise ParameterError(f"s must be an IT2GaussianUncertMean, got {type(s).__name__}")
    if int(n_points) != n_points or n_points < 3:
        raise ParameterError(f"n_points must be an integer >= 3, got {n_points!r}")
    if not (span_sigmas > 0.0 and np.isfinite(span_sigmas)):
        raise ParameterError(f"span_sigmas must be finite and > 0, got {span_sigmas!r}")
    if int(n_points) % 2 == 0:
        raise ParameterError(f"n_points must be odd (the mid mean is a grid node), got {n_points!r}")
    dl, dr = _centroid_offsets(0.5 * (s.m2 - s.m1), s.sigma, int(n_points), float(span_sigmas))
    return s.mid + dl, s.mid + dr
