"""Membership functions against the paper's eq. 21-22, written out pointwise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.fuzzy import GaussianSet, IT2GaussianUncertMean, load_preset


def gauss(m, s, x):
    return math.exp(-0.5 * ((x - m) / s) ** 2)


def paper_upper(m1, m2, s, x):
    """Eq. 21, branch by branch."""
    if x < m1:
        return gauss(m1, s, x)
    if x <= m2:
        return 1.0
    return gauss(m2, s, x)


def paper_lower(m1, m2, s, x):
    """Eq. 22, branch by branch."""
    if x <= (m1 + m2) / 2:
        return gauss(m2, s, x)
    return gauss(m1, s, x)


def paper_sets():
    p = load_preset("paper")
    return [v.it2_set(lab) for v in (p.hip, p.ankle, p.trunk) for lab in v.labels]


def probe_points(s: IT2GaussianUncertMean, rng) -> np.ndarray:
    """Breakpoints, their float neighbours, a dense grid and far points."""
    keys = [s.m1, s.m2, s.mid]
    near = [np.nextafter(k, d) for k in keys for d in (-np.inf, np.inf)]
    grid = np.linspace(s.m1 - 6 * s.sigma, s.m2 + 6 * s.sigma, 2001)
    rand = rng.uniform(s.m1 - 4 * s.sigma, s.m2 + 4 * s.sigma, 500)
    return np.concatenate([keys, near, grid, rand, [s.m1 - 30 * s.sigma, s.m2 + 30 * s.sigma]])


def test_it2_membership_matches_paper_formulas_pointwise(rng):
    for s in paper_sets() + [IT2GaussianUncertMean(0.3, 0.7, 0.05)]:
        x = probe_points(s, rng)
        up = s.upper(x)
        lo = s.lower(x)
        for xi, u, l in zip(x, up, lo):
            assert u == pytest.approx(paper_upper(s.m1, s.m2, s.sigma, xi), rel=1e-13, abs=1e-300)
            assert l == pytest.approx(paper_lower(s.m1, s.m2, s.sigma, xi), rel=1e-13, abs=1e-300)


def test_upper_dominates_lower_and_is_one_on_the_plateau(rng):
    for s in paper_sets():
        x = probe_points(s, rng)
        assert np.all(s.upper(x) >= s.lower(x))
        plateau = np.linspace(s.m1, s.m2, 101)
        assert np.all(s.upper(plateau) == 1.0)
        outside = np.array([np.nextafter(s.m1, -np.inf) - s.sigma, s.m2 + s.sigma])
        assert np.all(s.upper(outside) < 1.0)
        # Lower MF: below 1 unless the mean is certain; continuous at the mid.
        assert np.all(s.lower(x) <= 1.0)
        if s.m1 < s.m2:
            assert s.lower(s.mid) < 1.0
        left = s.lower(np.nextafter(s.mid, -np.inf))
        right = s.lower(np.nextafter(s.mid, np.inf))
        assert left == pytest.approx(right, rel=1e-12)


def test_certain_mean_is_the_type1_gaussian(rng):
    s = IT2GaussianUncertMean(0.1, 0.1, 0.02)
    g = GaussianSet(0.1, 0.02)
    x = rng.uniform(-0.1, 0.3, 300)
    np.testing.assert_allclose(s.upper(x), g(x), rtol=1e-15, atol=0)
    np.testing.assert_allclose(s.lower(x), g(x), rtol=1e-15, atol=0)
    for xi in x[:50]:
        assert g(xi) == pytest.approx(gauss(0.1, 0.02, xi), rel=1e-13)
    t1 = IT2GaussianUncertMean(0.027, 0.029, 0.01).type1()
    assert t1 == GaussianSet(0.028, 0.01)
    assert t1.centroid == 0.028


def test_log_memberships_do_not_underflow():
    s = IT2GaussianUncertMean(0.027, 0.029, 0.01)
    x = np.array([10.0, -10.0])
    assert np.all(s.upper(x) == 0.0)  # the grade itself underflows ...
    lu = s.log_upper(x)  # ... its logarithm does not
    np.testing.assert_allclose(lu, [-(10 - 0.029) ** 2 / 2e-4, -(10 + 0.027) ** 2 / 2e-4], rtol=1e-14)
    ll = s.log_lower(x)
    np.testing.assert_allclose(ll, [-(10 - 0.027) ** 2 / 2e-4, -(10 + 0.029) ** 2 / 2e-4], rtol=1e-14)


def test_shapes_are_preserved():
    s = IT2GaussianUncertMean(0.0, 1.0, 0.5)
    assert s.upper(np.zeros((2, 3, 4))).shape == (2, 3, 4)
    assert np.ndim(s.lower(0.2)) == 0
    assert GaussianSet(0.0, 1.0)(np.zeros(5)).shape == (5,)


def test_bad_parameters_and_nan_raise():
    with pytest.raises(ParameterError, match="m1 must be <= m2"):
        IT2GaussianUncertMean(0.2, 0.1, 0.01)
    with pytest.raises(ParameterError, match="sigma must be > 0"):
        IT2GaussianUncertMean(0.1, 0.2, 0.0)
    with pytest.raises(ParameterError, match="m2 must be finite"):
        IT2GaussianUncertMean(0.1, np.inf, 0.01)
    with pytest.raises(ParameterError, match="sigma must be > 0"):
        GaussianSet(0.0, -1.0)
    with pytest.raises(ParameterError, match="x contains NaN"):
        IT2GaussianUncertMean(0.1, 0.2, 0.01).upper([0.1, np.nan])
    with pytest.raises(ValueError, match="x contains NaN"):
        GaussianSet(0.0, 1.0)(np.nan)
