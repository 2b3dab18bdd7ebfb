"""T2FLC / T1FLC against a from-scratch reference, edge cases, monotonicity."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.fuzzy import T1FLC, T2FLC, GaussianSet, km_cos, load_preset

PAPER = load_preset("paper")


@pytest.fixture(scope="module")
def t2():
    return T2FLC.from_preset("paper")


@pytest.fixture(scope="module")
def t1():
    return T1FLC.from_preset("paper")


def reference_t2(flc: T2FLC, x_hip: float, x_ankle: float) -> float:
    """Eq. 25 + eq. 29-31 written out: set objects, rule loop, every switch point."""
    p = flc.preset
    fl, fu, cl, cr = [], [], [], []
    for k, a in enumerate(p.ankle.labels):
        for j, h in enumerate(p.hip.labels):
            sh, sa = p.hip.it2_set(h), p.ankle.it2_set(a)
            fl.append(float(sh.lower(x_hip) * sa.lower(x_ankle)))
            fu.append(float(sh.upper(x_hip) * sa.upper(x_ankle)))
            c = flc.consequent_intervals[p.rules[k][j]]
            cl.append(c[0])
            cr.append(c[1])
    fl, fu, cl, cr = map(np.array, (fl, fu, cl, cr))
    cand_l, cand_r = [], []
    ol, orr = np.argsort(cl), np.argsort(cr)
    for L in range(len(fl) + 1):
        w = np.concatenate((fu[ol][:L], fl[ol][L:]))
        cand_l.append(np.dot(w, cl[ol]) / w.sum())
        w = np.concatenate((fl[orr][:L], fu[orr][L:]))
        cand_r.append(np.dot(w, cr[orr]) / w.sum())
    return 0.5 * (min(cand_l) + max(cand_r))


def reference_t1(x_hip: float, x_ankle: float) -> float:
    p = PAPER
    num = den = 0.0
    for k, a in enumerate(p.ankle.labels):
        for j, h in enumerate(p.hip.labels):
            f = GaussianSet(p.hip.it2_set(h).mid, p.hip.sigma)(x_hip) * GaussianSet(
                p.ankle.it2_set(a).mid, p.ankle.sigma
            )(x_ankle)
            num += f * p.trunk.it2_set(p.rules[k][j]).mid
            den += f
    return num / den


def universe_inputs(rng, n):
    return rng.uniform(*PAPER.hip.universe, n), rng.uniform(*PAPER.ankle.universe, n)


def test_t2_matches_reference_pipeline(t2, rng):
    h, a = universe_inputs(rng, 60)
    h = np.concatenate((h, [0.028, 0.079, 0.13, 0.0]))  # on means, plateau edge, outside
    a = np.concatenate((a, [0.001, 0.1, 0.2, -0.05]))
    batch = t2(h, a)
    for i in range(h.size):
        ref = reference_t2(t2, float(h[i]), float(a[i]))
        assert t2(float(h[i]), float(a[i])) == pytest.approx(ref, abs=1e-15)
        assert batch[i] == pytest.approx(ref, abs=1e-15)


def test_t1_matches_reference_pipeline(t1, rng):
    h, a = universe_inputs(rng, 60)
    batch = t1(h, a)
    for i in range(h.size):
        ref = reference_t1(float(h[i]), float(a[i]))
        assert t1(float(h[i]), float(a[i])) == pytest.approx(ref, abs=1e-15)
        assert batch[i] == pytest.approx(ref, abs=1e-15)


def test_scalar_and_batched_paths_agree(t2, t1, rng):
    h, a = universe_inputs(rng, 3000)  # > one chunk boundary is not needed, > 256 is
    for flc in (t2, t1):
        batch = flc(h, a)
        scalar = np.array([flc(x, y) for x, y in zip(h.tolist(), a.tolist())])
        np.testing.assert_allclose(scalar, batch, rtol=0, atol=1e-16)


@pytest.mark.parametrize("method", ["km", "ekm"])
def test_type_reduction_methods_agree_inside_the_controller(t2, rng, method):
    h, a = universe_inputs(rng, 2000)
    other = T2FLC.from_preset("paper", method=method)
    np.testing.assert_allclose(other(h, a), t2(h, a), rtol=0, atol=1e-16)
    assert other(0.05, 0.05) == pytest.approx(t2(0.05, 0.05), abs=1e-16)


def test_merging_rules_with_equal_consequents_is_exact(t2, rng):
    # The controller reduces 9 consequent groups; km_cos on the raw 35 rules
    # (true firings, no rescaling) must give the same interval.
    h, a = universe_inputs(rng, 500)
    fl, fu = t2.firing(h, a)
    cl, cr = t2.rule_centroids
    yl, yr = km_cos(fl, fu, cl, cr)
    gl, gr = t2.interval(h, a)
    np.testing.assert_allclose(gl, yl, rtol=0, atol=1e-16)
    np.testing.assert_allclose(gr, yr, rtol=0, atol=1e-16)
    assert np.all(gl <= gr)
    lo = min(c[0] for c in t2.consequent_intervals.values())
    hi = max(c[1] for c in t2.consequent_intervals.values())
    assert np.all((gl >= lo) & (gr <= hi))


def test_certain_means_make_t2_equal_t1(rng):
    # With m1 = m2 everywhere, lower = upper and c_l = c_r: the IT2 system
    # *is* its type-1 counterpart.
    d = PAPER.to_dict()
    for var in (d["inputs"]["hip"], d["inputs"]["ankle"], d["output"]["trunk"]):
        var["sets"] = {lab: [0.5 * (m[0] + m[1])] * 2 for lab, m in var["sets"].items()}
    h, a = universe_inputs(rng, 400)
    t1 = T1FLC.from_dict(d)(h, a)
    np.testing.assert_allclose(T2FLC.from_dict(d, centroids="means")(h, a), t1, rtol=0, atol=1e-16)
    np.testing.assert_allclose(T2FLC.from_dict(d)(h, a), t1, rtol=0, atol=1e-15)
    # ... and T1FLC of the paper preset is the same as T1FLC of this preset.
    np.testing.assert_allclose(T1FLC.from_preset("paper")(h, a), t1, rtol=0, atol=1e-16)


def test_output_shapes(t2, t1):
    for flc in (t2, t1):
        assert isinstance(flc(0.08, 0.1), float)
        assert flc(np.zeros((3, 1)) + 0.08, np.linspace(0, 0.2, 4)).shape == (3, 4)
        # 0-d arrays take the scalar path and give the same number.
        assert flc(np.float64(0.08), np.array(0.1)) == flc(0.08, 0.1)
        assert flc(np.asarray(0.08), np.asarray(0.1)) == pytest.approx(flc(np.array([0.08]), 0.1)[0], abs=1e-16)
        assert flc([0.05, 0.06], 0.1).shape == (2,)
        assert flc(np.empty((0,)), 0.1).shape == (0,)
    fl, fu = t2.firing(np.zeros((2, 3)), 0.1)
    assert fl.shape == fu.shape == (2, 3, 35)
    assert t1.firing(0.08, 0.1).shape == (35,)
    with pytest.raises(ParameterError, match="do not broadcast"):
        t2(np.zeros(3), np.zeros(4))


def test_scaled_firing_has_unit_maximum(t2, rng):
    h, a = universe_inputs(rng, 100)
    fl, fu = t2.firing(h, a, scaled=True)
    np.testing.assert_array_equal(fu.max(axis=-1), 1.0)
    rfl, rfu = t2.firing(h, a)
    ratio = rfu.max(axis=-1, keepdims=True)
    np.testing.assert_allclose(fu * ratio, rfu, rtol=1e-12, atol=0)
    np.testing.assert_allclose(fl * ratio, rfl, rtol=1e-12, atol=0)


def test_every_firing_underflows_far_outside_the_universe(t2, t1):
    # At y_hip = 10 m every true firing strength is exactly 0.0: a naive
    # normalization would be 0/0.  Defined behaviour: the limit of the
    # Gaussian tails.  Only the UB hip column survives; its lower firings
    # vanish relative to the upper ones, so y_l = c_l(UB) and y_r = c_r(EB).
    fl, fu = t2.firing(10.0, 0.1)
    assert fu.max() == 0.0 and fl.max() == 0.0
    with pytest.raises(ParameterError, match="f_upper is zero"):
        km_cos(fl, fu, *t2.rule_centroids)
    ci = t2.consequent_intervals
    expected = 0.5 * (ci["UB"][0] + ci["EB"][1])
    for x in (10.0, 1e6, 1e300, np.inf):
        assert t2(x, 0.1) == pytest.approx(expected, abs=1e-15)
        assert t2(np.array([x]), 0.1)[0] == pytest.approx(expected, abs=1e-15)
    # Both inputs far away: a single rule, the edge cell of Table 2.
    assert t2(10.0, 10.0) == pytest.approx(sum(ci["EB"]) / 2, abs=1e-15)
    assert t2(-np.inf, -np.inf) == pytest.approx(sum(ci["ES"]) / 2, abs=1e-15)
    assert t2(-5.0, 5.0) == pytest.approx(sum(ci["US"]) / 2, abs=1e-15)  # cell (US, VB)
    # T1FLC: the UB column weighted by the ankle grades (VS, S -> UB; M, B, VB -> EB).
    g = {lab: GaussianSet(0.5 * (m1 + m2), 0.02)(0.1) for lab, m1, m2 in PAPER.ankle.sets}
    w_ub, w_eb = g["VS"] + g["S"], g["M"] + g["B"] + g["VB"]
    expected1 = (w_ub * 0.0167 + w_eb * 0.0292) / (w_ub + w_eb)
    assert t1(10.0, 0.1) == pytest.approx(expected1, abs=1e-15)
    assert t1(np.inf, np.inf) == pytest.approx(0.0292, abs=1e-15)


def test_nan_input_raises_value_error(t2, t1):
    for flc in (t2, t1):
        with pytest.raises(ValueError, match="y_hip"):
            flc(np.nan, 0.1)
        with pytest.raises(ValueError, match="y_ankle"):
            flc(0.1, np.nan)
        with pytest.raises(ValueError, match="y_ankle contains NaN"):
            flc([0.1, 0.2], [0.1, np.nan])
    with pytest.raises(ParameterError, match="y_hip must be real"):
        t2("left", 0.1)
    with pytest.raises(ParameterError, match="method"):
        T2FLC("paper", method="eiasc")


@pytest.fixture(scope="module")
def grid_outputs(t2, t1):
    h = np.linspace(*PAPER.hip.universe, 241)
    a = np.linspace(*PAPER.ankle.universe, 401)
    return h, a, t2(h[None, :], a[:, None]), t1(h[None, :], a[:, None])


def test_monotone_in_hip_over_the_universe(grid_outputs):
    # Table 2 rows are non-decreasing left to right everywhere.
    _, _, y2, y1 = grid_outputs
    assert np.diff(y2, axis=1).min() > 0.0
    assert np.diff(y1, axis=1).min() > 0.0


def test_monotone_in_ankle_except_around_the_flat_rows(grid_outputs):
    # Table 2 is non-decreasing down the ankle axis, but rows S, M and B are
    # identical in three columns (VS, M, VB) and pairwise equal in two more.
    # Outside the band where those flat rows dominate the output is
    # monotone; inside it the IT2 output dips by about 1.2e-5 m (pyit2fls
    # reproduces the dip): the lower MF of the ankle set M switches branch
    # at its mid mean and the type-reduced interval widens asymmetrically.
    # The type-1 counterpart has no dip.  This test pins both facts.
    _, a, y2, y1 = grid_outputs
    outside = (a <= 0.075) | (a >= 0.125)
    d2 = np.diff(y2, axis=0)
    steps_out = outside[:-1] & outside[1:]
    assert d2[steps_out].min() > 0.0
    band = ~outside
    dip = (np.maximum.accumulate(y2[band], axis=0) - y2[band]).max()
    assert 5e-6 < dip < 2e-5
    assert np.diff(y1, axis=0).min() > 0.0


def test_from_dict_is_independent_of_the_caller_dict(rng):
    d = PAPER.to_dict()
    flc = T2FLC.from_dict(d)
    y = flc(0.07, 0.05)
    d2 = copy.deepcopy(d)
    d["rules"]["S"][2] = "EB"  # mutating the caller's dict afterwards ...
    assert flc(0.07, 0.05) == y  # ... does not change the controller
    assert T2FLC.from_dict(d2)(0.07, 0.05) == y
