"""The lockstep loop's batched SRUKF/UKF/EKF: failures per run, timing shares."""

from __future__ import annotations

import numpy as np
import pytest

from t2biped import sim
from t2biped.estimation.batch import BatchStepError


def test_batch_call_fails_the_named_runs_and_repeats_for_the_others() -> None:
    calls, failed = [], []

    def call(sel):
        calls.append(sel.copy())
        if sel[1]:
            raise BatchStepError("run 1 diverged", [1])

    done = sim._batch_call(call, np.array([True, True, False, True]), lambda b, exc: failed.append(b))
    assert failed == [1] and done.tolist() == [True, False, False, True]
    assert [c.tolist() for c in calls] == [[True, True, False, True], [True, False, False, True]]


def test_batch_call_falls_back_to_one_run_at_a_time() -> None:
    failed = []

    def call(sel):
        if sel[2] or sel.sum() > 1:
            raise np.linalg.LinAlgError("no run named")

    done = sim._batch_call(call, np.ones(3, dtype=bool), lambda b, exc: failed.append(b))
    assert failed == [2] and done.tolist() == [True, True, False]


@pytest.mark.parametrize("estimator", ["ukf", "ekf"])
def test_ukf_ekf_alone_equal_in_lockstep(estimator) -> None:
    config = sim.SimConfig(controller="t2flc", estimator=estimator, preset="calibrated")
    batch = sim.simulate_many(config, [5, 2, 7])
    alone = sim.simulate(config, 2)
    for name in alone.arrays:
        np.testing.assert_array_equal(batch[1][name], alone[name], err_msg=name)
    assert batch[1].meta == alone.meta


def test_timing_shares_a_batched_call_among_its_runs() -> None:
    from t2biped.experiments.timing import RunShare, estimator_timer

    config = sim.SimConfig(controller="t2flc", estimator="srukf", preset="calibrated")
    original = sim.make_batch_estimator
    with estimator_timer() as probe:
        timed = sim.simulate_many(config, [0, 1, 2], estimator_wrapper=probe.wrap)
    assert sim.make_batch_estimator is original
    for a, b in zip(timed, sim.simulate_many(config, [0, 1, 2])):  # timing changes no number
        np.testing.assert_array_equal(a["x_est"], b["x_est"])
    assert len(probe.estimators) == 3 and all(isinstance(e, RunShare) for e in probe.estimators)
    assert all(e.n_update == 41 and e.n_predict == 40 for e in probe.estimators)
    shares = [e.predict_s + e.update_s for e in probe.estimators]
    assert min(shares) > 0 and max(shares) == pytest.approx(min(shares), rel=1e-9)  # all active throughout
    assert probe.timing()["estimator_s"] == pytest.approx(sum(shares))
