"""The tuning objective: closed-loop tip rate and MZSM, lexicographic scalar."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from t2biped.errors import ParameterError, SimulationError
from t2biped.sim import SimConfig, simulate_many, summarize
from t2biped.tuning.objective import Objective, evaluate, run_outcomes, score
from t2biped.tuning.params import ParamSpace

QUIET = SimConfig(controller="t2flc", estimator="none", preset="calibrated", process_noise=0.0,
                  measurement_noise=0.0)
NOISY = SimConfig(controller="t2flc", estimator="srukf", preset="calibrated")


def _by_hand(config, seeds):
    recs = [summarize(r) for r in simulate_many(config, seeds)]
    return np.mean([r["tipped"] or r["fell"] for r in recs]), np.mean([r["mzsm"] for r in recs])


@pytest.mark.parametrize("kind", ["t2", "t1"])
def test_the_calibrated_theta_reproduces_the_calibrated_loop(kind):
    # Independent path: the loop's own make_flc with preset="calibrated".
    config = dataclasses.replace(NOISY, controller=f"{kind}flc")
    seeds = [0, 1]
    space = ParamSpace("calibrated", kind=kind)
    tip, mzsm = evaluate(space.encode("calibrated"), kind, config, seeds, space=space)
    tip0, mzsm0 = _by_hand(config, seeds)
    assert tip == tip0
    assert mzsm == pytest.approx(mzsm0, rel=1e-9, abs=1e-12)


def test_a_bad_controller_scores_worse():
    space = ParamSpace("calibrated", kind="t2")
    good = space.encode("calibrated")
    bad = good.copy()
    bad[:9] = space.bounds[0, 0]              # every consequent at the back of the universe
    tip_g, m_g = evaluate(good, "t2", QUIET, [0], space=space)
    tip_b, m_b = evaluate(bad, "t2", QUIET, [0], space=space)
    # The noise-free calibrated step keeps the margin it was fitted for.
    from t2biped.tuning.calibrate import TARGET_MARGIN

    assert tip_g == 0.0 and m_g > TARGET_MARGIN
    assert (tip_b, -m_b) > (tip_g, -m_g)
    obj = Objective(QUIET, (0,), space=space)
    assert obj(bad) > obj(good)
    assert obj(good) == pytest.approx(score(0.0, m_g, 1))


def test_score_is_lexicographic_in_tip_count_then_margin():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 7, 50):
        k = rng.integers(0, n + 1, 400)
        m = rng.uniform(-0.05, 0.05, 400)
        m[:5] = [-0.05, 0.05, 0.0, -0.05, 0.05]
        k[:5] = [0, 1, 0, n, 0]
        j = np.array([score(ki / n, mi, n) for ki, mi in zip(k, m)])
        order_j = np.argsort(j, kind="stable")
        order_lex = np.lexsort((-m, k))
        assert np.array_equal(k[order_j], k[order_lex])
        assert np.array_equal(m[order_j], m[order_lex])
    # Worst margin with k tips still beats the best margin with k + 1 tips.
    assert score(0.0, -0.05, 3) < score(1 / 3, 0.05, 3)
    # Below -h the margin is clipped: ties.
    assert score(1.0, -0.2, 3) == score(1.0, -0.05, 3)


def test_failed_runs_count_as_tipped_with_the_worst_margin():
    rec = simulate_many(QUIET, [0])[0]
    failed, mzsm = run_outcomes([rec, SimulationError("diverged")], 0.05)
    assert failed.tolist() == [False, True]
    assert mzsm[1] == -0.05 and mzsm[0] == pytest.approx(summarize(rec)["mzsm"])


def test_objective_pickles_and_gives_the_same_number():
    obj = Objective(QUIET, [0])
    theta = obj.space.encode("calibrated")
    clone = pickle.loads(pickle.dumps(obj))
    assert clone(theta) == obj(theta)
    assert obj.bounds.shape == (12, 2)


def test_model_error_path():
    names = {f.name for f in dataclasses.fields(SimConfig)}
    theta = ParamSpace().encode("calibrated")
    # Zero is the nominal plant and always works.
    assert evaluate(theta, "t2", QUIET, [0], model_error=0.0, payload=0.0) == evaluate(theta, "t2", QUIET, [0])
    if "model_error" not in names:
        with pytest.raises(NotImplementedError, match="SimConfig.model_error"):
            evaluate(theta, "t2", QUIET, [0], model_error=0.1)
        with pytest.raises(NotImplementedError, match="SimConfig.model_error"):
            Objective(QUIET, [0], model_error=0.1)
    if "payload" not in names:
        with pytest.raises(NotImplementedError, match="SimConfig.payload"):
            evaluate(theta, "t2", QUIET, [0], payload=0.1)


def test_bad_inputs():
    theta = ParamSpace().encode("calibrated")
    with pytest.raises(ParameterError, match="kind must be one of"):
        evaluate(theta, "t3", QUIET, [0])
    with pytest.raises(ParameterError, match="differs from the space's kind 't1'"):
        evaluate(theta, "t2", QUIET, [0], space=ParamSpace(kind="t1"))
    with pytest.raises(ParameterError, match="at least one seed"):
        evaluate(theta, "t2", QUIET, [])
    with pytest.raises(ParameterError, match="non-negative integers, got -1"):
        Objective(QUIET, [0, -1])
    with pytest.raises(ParameterError, match="must be a fuzzy controller"):
        evaluate(theta, "t2", dataclasses.replace(QUIET, controller="ctc"), [0])
    with pytest.raises(ParameterError, match="sim_config must be a t2biped.sim.SimConfig"):
        evaluate(theta, "t2", {"controller": "t2flc"}, [0])
    with pytest.raises(ParameterError, match="model_error must be a finite number >= 0"):
        evaluate(theta, "t2", QUIET, [0], model_error=-0.1)
    with pytest.raises(ParameterError, match="tip_rate must lie in"):
        score(1.5, 0.0, 2)
    with pytest.raises(ParameterError, match="n_runs must be"):
        score(0.0, 0.0, 0)
