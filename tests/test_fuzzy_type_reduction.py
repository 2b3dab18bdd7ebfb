"""Centre-of-sets type reduction against independent oracles.

Oracles: (1) enumeration of every vertex of the firing box (2^M ratios;
a linear-fractional function over a box attains its extrema at vertices),
(2) enumeration of every switch point with each candidate summed directly
(no prefix sums, no iteration), (3) closed forms for tiny rule bases.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.fuzzy import km_cos, weighted_average

METHODS = ("exact", "km", "ekm")


def brute_vertices(fl, fu, cl, cr):
    """min / max of sum w c / sum w over all 2^M vertices with sum w > 0."""
    m = len(fl)
    bits = np.array(list(itertools.product((False, True), repeat=m)))
    w = np.where(bits, fu, fl)
    den = w.sum(axis=1)
    ok = den > 0
    return float(np.min(w[ok] @ cl / den[ok])), float(np.max(w[ok] @ cr / den[ok]))


def brute_switch(fl, fu, cl, cr):
    """Every switch point L = 0..M, each candidate summed from scratch."""
    m = len(fl)
    best_l, best_r = np.inf, -np.inf
    ol = np.argsort(cl, kind="stable")
    orr = np.argsort(cr, kind="stable")
    for L in range(m + 1):
        w = np.concatenate((fu[ol][:L], fl[ol][L:]))
        if w.sum() > 0:
            best_l = min(best_l, float(np.dot(w, cl[ol]) / w.sum()))
        w = np.concatenate((fl[orr][:L], fu[orr][L:]))
        if w.sum() > 0:
            best_r = max(best_r, float(np.dot(w, cr[orr]) / w.sum()))
    return best_l, best_r


def random_rule_base(rng, m, kind):
    """Firing intervals and centroids of one of several awkward kinds."""
    if kind == "ties":
        pool = rng.uniform(-1.0, 1.0, size=max(1, m // 3))
        cl = rng.choice(pool, size=m)
    else:
        cl = rng.uniform(-1.0, 1.0, size=m)
    cr = cl if kind == "point" else cl + rng.uniform(0.0, 0.3, size=m)
    if kind == "ties":
        cr = np.where(rng.uniform(size=m) < 0.5, cl, cr)
    fu = rng.uniform(0.0, 1.0, size=m)
    fl = fu * rng.uniform(0.0, 1.0, size=m)
    if kind == "zero_lower":
        fl[rng.uniform(size=m) < 0.7] = 0.0
    elif kind == "all_zero_lower":
        fl[:] = 0.0
    elif kind == "equal":
        fl = fu.copy()
    elif kind == "inert":  # rules that do not fire at all (f = F = 0)
        dead = rng.uniform(size=m) < 0.4
        fu[dead] = 0.0
        fl[dead] = 0.0
    elif kind == "tiny":  # firing strengths far from 1 (scale invariance)
        fu *= 1e-200
        fl *= 1e-200
    if not (fu > 0).any():
        fu[rng.integers(m)] = 0.5
    return fl, fu, cl, cr


KINDS = ("generic", "ties", "zero_lower", "all_zero_lower", "equal", "inert", "point", "tiny")


def test_vertex_oracle_agrees_with_switch_oracle(rng):
    # The two oracles are independent derivations; check them on each other
    # before trusting either.
    for t in range(400):
        m = int(rng.integers(1, 9))
        args = random_rule_base(rng, m, KINDS[t % len(KINDS)])
        assert np.allclose(brute_vertices(*args), brute_switch(*args), rtol=0, atol=1e-13)


def test_all_methods_match_vertex_enumeration_small_m(rng):
    for t in range(600):
        m = int(rng.integers(1, 11))
        args = random_rule_base(rng, m, KINDS[t % len(KINDS)])
        truth = brute_vertices(*args)
        for method in METHODS:
            yl, yr = km_cos(*args, method=method)
            assert abs(yl - truth[0]) <= 1e-12 and abs(yr - truth[1]) <= 1e-12, (method, args)


@pytest.mark.parametrize("method", METHODS)
def test_batched_methods_match_switch_enumeration_m_1_to_50(rng, method):
    # Thousands of rule bases, M = 1..50, every awkward kind; one batched call
    # per (M, kind) so that the batch axis is exercised too.
    n_checked = 0
    for m in range(1, 51):
        for kind in KINDS:
            bases = [random_rule_base(rng, m, kind) for _ in range(8)]
            fl, fu, cl, cr = (np.array(x) for x in zip(*bases))
            yl, yr = km_cos(fl, fu, cl, cr, method=method)
            assert yl.shape == yr.shape == (8,)
            for i, b in enumerate(bases):
                tl, tr = brute_switch(*b)
                assert abs(yl[i] - tl) <= 1e-12, (method, m, kind)
                assert abs(yr[i] - tr) <= 1e-12, (method, m, kind)
                n_checked += 1
    assert n_checked == 50 * len(KINDS) * 8


@pytest.mark.parametrize("method", METHODS)
def test_wide_batch_with_shared_centroids(rng, method):
    # >= 256 rule bases sharing one centroid vector: the shared-sort path
    # and the row-loop prefix sums of the kernels.
    m, n = 23, 700
    cl = np.sort(rng.uniform(-1, 1, m))
    cr = cl + rng.uniform(0, 0.2, m)
    fu = rng.uniform(0, 1, (n, m))
    fl = fu * rng.uniform(0, 1, (n, m)) * (rng.uniform(size=(n, m)) < 0.6)
    yl, yr = km_cos(fl, fu, cl, cr, method=method)
    for i in range(0, n, 7):
        tl, tr = brute_switch(fl[i], fu[i], cl, cr)
        assert abs(yl[i] - tl) <= 1e-12 and abs(yr[i] - tr) <= 1e-12
    # Shuffling the rules (with their centroids) must not matter.
    perm = rng.permutation(m)
    yl2, yr2 = km_cos(fl[:, perm], fu[:, perm], cl[perm], cr[perm], method=method)
    np.testing.assert_allclose(yl2, yl, rtol=0, atol=1e-14)
    np.testing.assert_allclose(yr2, yr, rtol=0, atol=1e-14)


def test_leading_batch_axes_and_broadcasting(rng):
    fu = rng.uniform(0, 1, (3, 4, 6))
    fl = 0.5 * fu
    c = np.linspace(-1, 1, 6)
    yl, yr = km_cos(fl, fu, c, c + 0.1)
    assert yl.shape == yr.shape == (3, 4)
    for i, j in itertools.product(range(3), range(4)):
        tl, tr = brute_switch(fl[i, j], fu[i, j], c, c + 0.1)
        assert abs(yl[i, j] - tl) <= 1e-13 and abs(yr[i, j] - tr) <= 1e-13
    one = km_cos(fl[0, 0], fu[0, 0], c, c + 0.1)
    assert np.ndim(one[0]) == 0 and float(one[0]) == pytest.approx(float(yl[0, 0]), abs=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_two_rules_closed_form(rng, method):
    # c1 < c2: y_l gives the upper firing to rule 1 and the lower to rule 2,
    # y_r the opposite (eq. 29-30 with M = 2, L = R = 1).
    yl, yr = km_cos([0.25, 0.5], [1.0, 1.0], [0.0, 1.0], [0.0, 1.0], method=method)
    assert yl == pytest.approx(1.0 / 3.0, abs=1e-15)  # (0*1 + 1*0.5) / 1.5
    assert yr == pytest.approx(0.8, abs=1e-15)  # (0*0.25 + 1*1) / 1.25
    for _ in range(200):
        c1, c2 = np.sort(rng.uniform(-1, 1, 2))
        d1, d2 = rng.uniform(0, 0.3, 2)
        fu = rng.uniform(0.01, 1, 2)
        fl = fu * rng.uniform(0, 1, 2)
        yl, yr = km_cos(fl, fu, [c1, c2], [c1 + d1, c2 + d2], method=method)
        el = (fu[0] * c1 + fl[1] * c2) / (fu[0] + fl[1])
        # Right end: sorted by c_r, which may swap the two rules.
        (a, fa, Fa), (b, fb, Fb) = sorted([(c1 + d1, fl[0], fu[0]), (c2 + d2, fl[1], fu[1])])
        er = (fa * a + Fb * b) / (fa + Fb)
        assert abs(yl - el) <= 1e-14 and abs(yr - er) <= 1e-14


@pytest.mark.parametrize("method", METHODS)
def test_three_rule_case_where_pyit2fls_ekm_is_wrong(method):
    # pyit2fls 0.9 EKM returns y_l = 4/3 here (switch point off by one).
    # Switch points: L=0: 2, L=1: 4/3, L=2: 8/7, L=3: 16/9, so y_l = 8/7;
    # y_r: R=0: 3, R=1: 3 (tie), R=2: 2, so y_r = 3.
    yl, yr = km_cos([0.25, 0.0, 0.25], [0.5, 1.0, 0.75], [0.0, 1.0, 4.0], [0.0, 1.0, 4.0], method=method)
    assert yl == pytest.approx(8.0 / 7.0, abs=1e-15)
    assert yr == pytest.approx(3.0, abs=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_lower_equal_upper_reduces_to_type1_weighted_average(rng, method):
    f = rng.uniform(0, 1, (50, 12))
    c = rng.uniform(-2, 2, 12)
    yl, yr = km_cos(f, f, c, c, method=method)
    expected = (f @ c) / f.sum(axis=1)
    np.testing.assert_allclose(yl, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(yr, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(weighted_average(f, c), expected, rtol=0, atol=1e-15)


def test_order_and_hull_and_single_rule(rng):
    for t in range(300):
        m = int(rng.integers(1, 30))
        fl, fu, cl, cr = random_rule_base(rng, m, KINDS[t % len(KINDS)])
        yl, yr = km_cos(fl, fu, cl, cr)
        active = fu > 0
        assert yl <= yr + 1e-15
        assert cl[active].min() - 1e-15 <= yl and yr <= cr[active].max() + 1e-15
    # One rule: the output interval is its centroid interval, whatever the firing.
    for method in METHODS:
        assert km_cos([0.0], [0.3], [1.5], [2.5], method=method) == pytest.approx((1.5, 2.5), abs=0)


def test_scale_invariance(rng):
    fl, fu, cl, cr = random_rule_base(rng, 17, "generic")
    ref = km_cos(fl, fu, cl, cr)
    for s in (1e-300, 1e-5, 7.0, 1e300):
        got = km_cos(fl * s, fu * s, cl, cr)
        assert got == pytest.approx(ref, abs=1e-13)


def test_bad_input_names_the_argument():
    c = [0.0, 1.0]
    with pytest.raises(ParameterError, match="f_upper is zero for every rule"):
        km_cos([0.0, 0.0], [0.0, 0.0], c, c)
    with pytest.raises(ParameterError, match="f_upper must be >= f_lower"):
        km_cos([0.5, 0.5], [0.4, 1.0], c, c)
    with pytest.raises(ParameterError, match="f_lower must be >= 0"):
        km_cos([-0.1, 0.5], [0.4, 1.0], c, c)
    with pytest.raises(ParameterError, match="c_right must be >= c_left"):
        km_cos([0.1, 0.5], [0.4, 1.0], c, [-1.0, 1.0])
    with pytest.raises(ParameterError, match="f_lower contains NaN"):
        km_cos([np.nan, 0.5], [0.4, 1.0], c, c)
    with pytest.raises(ParameterError, match="c_left must be finite"):
        km_cos([0.1, 0.5], [0.4, 1.0], [np.inf, 1.0], [np.inf, 1.0])
    with pytest.raises(ParameterError, match="do not broadcast"):
        km_cos([0.1, 0.5, 0.2], [0.4, 1.0], c, c)
    with pytest.raises(ParameterError, match="rule axis"):
        km_cos(0.1, 0.4, 0.0, 0.0)
    with pytest.raises(ParameterError, match="method"):
        km_cos([0.1, 0.5], [0.4, 1.0], c, c, method="eiasc")
    with pytest.raises(ValueError):  # ParameterError is a ValueError
        weighted_average([0.0, 0.0], c)
