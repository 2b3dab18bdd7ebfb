"""Centroid interval of an IT2 consequent set against the continuous truth.

The oracle solves the continuous Karnik-Mendel fixed point
    y = (int_{-inf}^{y} x upper + int_{y}^{inf} x lower) / (same without x)
(for c_l; c_r swaps upper and lower) with the Gaussian integrals in closed
form (erf) and a bracketing root finder: no grid at all.
"""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq
from scipy.special import erf

from t2biped.errors import ParameterError
from t2biped.fuzzy import IT2GaussianUncertMean, T2FLC, centroid_interval, load_preset


def _gauss_moments(a, b, m, s):
    """(int_a^b N(m,s), int_a^b x N(m,s)) in closed form."""
    r = s * math.sqrt(2.0)
    i0 = s * math.sqrt(math.pi / 2.0) * (erf((b - m) / r) - erf((a - m) / r))
    ea = 0.0 if a == -math.inf else math.exp(-((a - m) ** 2) / (2 * s * s))
    eb = 0.0 if b == math.inf else math.exp(-((b - m) ** 2) / (2 * s * s))
    return i0, m * i0 + s * s * (ea - eb)


def _moments(pieces, a, b, s):
    i0 = i1 = 0.0
    for lo, hi, m in pieces:
        lo, hi = max(lo, a), min(hi, b)
        if lo >= hi:
            continue
        if m is None:  # the plateau of the upper MF
            i0 += hi - lo
            i1 += 0.5 * (hi * hi - lo * lo)
        else:
            j0, j1 = _gauss_moments(lo, hi, m, s)
            i0 += j0
            i1 += j1
    return i0, i1


def continuous_centroid(m1, m2, s):
    inf = math.inf
    upper = [(-inf, m1, m1), (m1, m2, None), (m2, inf, m2)]  # eq. 21
    mid = 0.5 * (m1 + m2)
    lower = [(-inf, mid, m2), (mid, inf, m1)]  # eq. 22

    def g(y, left):
        a, b = (upper, lower) if left else (lower, upper)
        a0, a1 = _moments(a, -inf, y, s)
        b0, b1 = _moments(b, y, inf, s)
        return (a1 + b1) / (a0 + b0) - y

    cl = brentq(lambda y: g(y, True), mid - 10 * s, mid, xtol=1e-16, rtol=1e-15)
    cr = brentq(lambda y: g(y, False), mid, mid + 10 * s, xtol=1e-16, rtol=1e-15)
    return cl, cr


@pytest.mark.parametrize("var", ["hip", "ankle", "trunk"])
def test_paper_sets_match_continuous_centroid(var):
    v = getattr(load_preset("paper"), var)
    for lab in v.labels:
        s = v.it2_set(lab)
        cl, cr = centroid_interval(s)
        tl, tr = continuous_centroid(s.m1, s.m2, s.sigma)
        assert abs(cl - tl) <= 1e-10 * s.sigma and abs(cr - tr) <= 1e-10 * s.sigma, lab
        # The centroid of the footprint is wider than the interval of means.
        assert cl < s.m1 and cr > s.m2


def test_wide_footprint_matches_continuous_centroid():
    s = IT2GaussianUncertMean(0.3, 0.7, 0.05)  # m2 - m1 = 8 sigma
    cl, cr = centroid_interval(s)
    tl, tr = continuous_centroid(0.3, 0.7, 0.05)
    assert abs(cl - tl) <= 1e-7 * s.sigma and abs(cr - tr) <= 1e-7 * s.sigma
    # Far wider than [m1, m2] here: about 2.9 sigma beyond each mean.
    assert tl == pytest.approx(0.15203188447, abs=1e-10)


def test_symmetry_translation_and_degenerate_set():
    s = IT2GaussianUncertMean(-0.0728, -0.0708, 0.01)
    cl, cr = centroid_interval(s)
    assert cl + cr == pytest.approx(s.m1 + s.m2, abs=1e-15)
    shifted = centroid_interval(IT2GaussianUncertMean(s.m1 + 1.0, s.m2 + 1.0, 0.01))
    assert shifted == pytest.approx((cl + 1.0, cr + 1.0), abs=1e-14)
    d = centroid_interval(IT2GaussianUncertMean(0.5, 0.5, 0.1))
    assert d == pytest.approx((0.5, 0.5), abs=1e-15)


def test_grid_refinement_converges():
    s = IT2GaussianUncertMean(0.0, 0.002, 0.02)
    truth = continuous_centroid(0.0, 0.002, 0.02)[0]
    coarse = abs(centroid_interval(s, n_points=2001)[0] - truth)
    fine = abs(centroid_interval(s, n_points=20001)[0] - truth)
    assert fine < coarse / 50  # second order in the grid step


def test_controller_uses_the_km_centroids_or_the_means():
    km = T2FLC.from_preset("paper")
    means = T2FLC.from_preset("paper", centroids="means")
    tr = km.preset.trunk
    for lab, m1, m2 in tr.sets:
        assert km.consequent_intervals[lab] == centroid_interval(tr.it2_set(lab))
        assert means.consequent_intervals[lab] == (m1, m2)
    # The simplification barely matters for the paper's narrow footprints,
    # but it is not the same controller.
    y_km, y_means = km(0.07, 0.12), means(0.07, 0.12)
    assert 0 < abs(y_km - y_means) < 1e-6


def test_bad_grid_arguments():
    s = IT2GaussianUncertMean(0.0, 1.0, 0.5)
    with pytest.raises(ParameterError, match="odd"):
        centroid_interval(s, n_points=1000)
    with pytest.raises(ParameterError, match="n_points"):
        centroid_interval(s, n_points=1)
    with pytest.raises(ParameterError, match="span_sigmas"):
        centroid_interval(s, span_sigmas=0.0)
    with pytest.raises(ParameterError, match="IT2GaussianUncertMean"):
        centroid_interval((0.0, 1.0, 0.5))
    with pytest.raises(ParameterError, match="centroids"):
        T2FLC("paper", centroids="exact")
