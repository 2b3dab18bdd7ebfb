"""The integrators' defaults are the cheapest DP5 choices meeting the measured bars."""

import pytest

from t2biped.dynamics.process import DEFAULT_SUBSTEPS
from t2biped.dynamics.integration import BAR_MARGIN, FILTER_BAR, PLANT_BAR, choose, measure, sample_states
from t2biped.sim import SimConfig


@pytest.fixture(scope="module")
def rows():
    X, U = sample_states()
    cands = [("dp5", n) for n in (1, 2, 3, SimConfig().plant_substeps)]
    return {r.substeps: r for r in measure(X, U, candidates=sorted(set(cands)))}


@pytest.fixture(scope="module")
def cheaper():
    """The candidates cheaper than DP5 x 2 (12 ABA evaluations per state) of any method."""
    X, U = sample_states()
    return measure(X, U, candidates=[("rk4", 1), ("rk4", 2), ("dp5", 1), ("rk6", 1), ("tsit5", 1), ("dp5", 2)])


def test_nothing_cheaper_than_dp5_x2_meets_the_filter_bar_with_the_defaults_margin(cheaper):
    # issue 24: the filters' integrator re-chosen by its bar, over every method, with the 2x margin the
    # defaults keep: RK6 x 1 (7 ABA) misses the bar by 5x, DP5 x 1 (6) by 1.2x, RK4 x 2 (8) by 7x;
    # Tsit5 x 1 (6) is within the bar (8.5e-7 rad) but not within half of it
    best = choose(cheaper, FILTER_BAR / BAR_MARGIN, None)
    assert (best.integrator, best.substeps, best.aba_calls) == ("dp5", DEFAULT_SUBSTEPS, 12)
    tsit5 = next(r for r in cheaper if r.integrator == "tsit5")
    assert tsit5.aba_calls == 6 and tsit5.max_angle_error > FILTER_BAR / BAR_MARGIN


def test_plant_default_meets_its_bar_with_margin(rows):
    assert rows[SimConfig().plant_substeps].max_angle_error <= PLANT_BAR / BAR_MARGIN


def test_filter_default_meets_its_bar_and_one_substep_fewer_has_no_margin(rows):
    # DP5 x 1 sits at the bar (1.0-1.2e-6 rad, depending on the states); x 2 has a 17x margin
    assert rows[DEFAULT_SUBSTEPS].max_angle_error <= FILTER_BAR / 10
    assert rows[DEFAULT_SUBSTEPS - 1].max_angle_error > FILTER_BAR / 2
    assert choose(list(rows.values()), FILTER_BAR / BAR_MARGIN).substeps == DEFAULT_SUBSTEPS


def test_error_falls_at_the_method_order(rows):
    # global error of a 5th-order method over a fixed T ~ h^5: halving h divides it by ~2^5 = 32;
    # we ask for at least 2^4 (the states are not in the asymptotic regime everywhere)
    assert rows[1].max_angle_error / rows[2].max_angle_error > 16


def test_the_wider_sample_reports_the_defaults_errors_per_reading():
    from t2biped.dynamics.integration import measure_wide

    wide = measure_wide(seeds=(0,), readings=("model",))
    X, U = sample_states((0,), every=1, sigma_points=False, readings=("model",))
    rows = {r.substeps: r for r in measure(X, U, candidates=[("dp5", DEFAULT_SUBSTEPS),
                                                             ("dp5", SimConfig().plant_substeps)])}
    assert [(w.substeps, w.bar) for w in wide] == [(SimConfig().plant_substeps, PLANT_BAR),
                                                   (DEFAULT_SUBSTEPS, FILTER_BAR)]
    for w in wide:
        assert w.n_states == len(X) and w.max_angle_error == rows[w.substeps].max_angle_error
        assert w.p99_angle_error <= w.max_angle_error
        assert (w.n_over_bar > 0) == (w.max_angle_error > w.bar)
