"""The Figure 2 loop: honest metrics, determinism, tracking, compensation, bad input."""

import numpy as np
import pinocchio as pin
import pytest

from t2biped.errors import ParameterError
from t2biped.fuzzy import load_preset
from t2biped.gaits.paper_step import GaitParams
from t2biped.records.run_files import records_equal
from t2biped.robot.model import stance_model
from t2biped.robot.zmp import margin, zmp, zmp_link_sum
from t2biped.sim import SimConfig, parse_noise, simulate, summarize
from t2biped.tuning.calibrate import calibrated_preset_dict

NOISE_FREE = dict(process_noise=0.0, measurement_noise=0.0)


@pytest.fixture(scope="module")
def ctc_clean():
    return simulate(SimConfig(controller="ctc", estimator="none", **NOISE_FREE), seed=0)


@pytest.fixture(scope="module")
def t2_srukf_noisy():
    return simulate(SimConfig(controller="t2flc", estimator="srukf", preset="calibrated"), seed=3)


def test_recorded_zmp_is_the_true_one(t2_srukf_noisy):
    """The ZMP in the record is recomputed from the recorded true state and
    the plant's acceleration ABA(x_true, tau), by an independent formula."""
    r = t2_srukf_noisy
    model = stance_model()
    data = model.createData()
    for k in range(r.n_samples):
        q, v = r.x_true[k, :6], r.x_true[k, 6:]
        a = pin.aba(model, data, q, v, r.tau[k])
        assert np.allclose(a, r.a_true[k], atol=1e-12)
        assert np.allclose(zmp_link_sum(model, data, q, v, a), r.zmp_true[k], atol=1e-10)
    m = margin(r.zmp_true[:, 0], r.meta["heel_x"], r.meta["toe_x"])
    assert np.array_equal(m, r.margin)
    assert summarize(r)["mzsm"] == pytest.approx(m.mean(), abs=1e-15)
    # the believed ZMP is the estimate's, and differs from the truth
    k = 10
    q, v = r.x_est[k, :6], r.x_est[k, 6:]
    if r.zmp_believed_valid[k]:
        assert np.allclose(zmp(model, data, q, v, pin.aba(model, data, q, v, r.tau[k])), r.zmp_believed[k])
    assert not np.allclose(r.zmp_believed, r.zmp_true)


def test_noise_free_ctc_tracks_the_plan(ctc_clean):
    r = ctc_clean
    assert np.array_equal(r.y_meas, r.x_true) and np.array_equal(r.x_est, r.x_true)
    err_paper_T = np.abs(r.x_true[:, :6] - r.x_ref[:, :6]).max()
    assert err_paper_T < 0.06  # the zero-order hold at T = 0.025 s costs a few centiradians
    fine = simulate(SimConfig(controller="ctc", estimator="none", gait=GaitParams(dt=0.0025), **NOISE_FREE))
    err_fine = np.abs(fine.x_true[:, :6] - fine.x_ref[:, :6]).max()
    assert err_fine < 5e-3 and err_fine < err_paper_T / 7  # first order in T: the hold, not the law


def test_trunk_compensation_raises_the_margin_noise_free(ctc_clean):
    t2 = simulate(SimConfig(controller="t2flc", estimator="none", preset="calibrated", **NOISE_FREE))
    assert summarize(t2)["mzsm"] > summarize(ctc_clean)["mzsm"] + 0.003
    assert np.all(t2.margin > 0), "the calibrated T2FLC keeps the ZMP on the sole at every sample"
    assert summarize(ctc_clean)["samples_outside"] > 0
    assert np.any(np.abs(t2.lean_ref) > 0.1)


def test_same_seed_same_record_different_seed_different():
    config = SimConfig(controller="t2flc", estimator="srukf")
    a, b = simulate(config, seed=7), simulate(config, seed=7)
    assert records_equal(a, b)
    c = simulate(config, seed=8)
    assert not records_equal(a, c)


def test_noise_has_the_configured_variance():
    config = SimConfig(controller="ctc", estimator="none", process_noise=0.0, measurement_noise=4e-4)
    residuals = np.concatenate([(lambda r: r.y_meas - r.x_true)(simulate(config, s)) for s in range(6)])
    assert residuals.var() == pytest.approx(4e-4, rel=0.1)
    assert abs(residuals.mean()) < 3 * np.sqrt(4e-4 / residuals.size)


@pytest.mark.parametrize("estimator", ["ukf", "ekf"])
def test_every_estimator_plugs_in(estimator):
    r = simulate(SimConfig(controller="t2flc", estimator=estimator), seed=1)
    assert r.config["estimator"] == estimator
    assert summarize(r)["mse"] < 1e-3  # better than reading the measurement (variance 1e-3)


def test_calibrated_preset_file_is_what_the_procedure_gives():
    shipped = load_preset("calibrated").to_dict()
    fresh = load_preset(calibrated_preset_dict()).to_dict()
    for var in ("hip", "ankle"):
        assert shipped["inputs"][var]["sets"].keys() == fresh["inputs"][var]["sets"].keys()
    for label, (m1, m2) in fresh["output"]["trunk"]["sets"].items():
        assert np.allclose(shipped["output"]["trunk"]["sets"][label], [m1, m2], atol=1e-9), label
    assert shipped["rules"] == fresh["rules"] == load_preset("paper").to_dict()["rules"]


@pytest.mark.parametrize("kwargs, message", [
    (dict(controller="lqr"), "controller"),
    (dict(estimator="kalman"), "estimator"),
    (dict(preset="mine"), "preset"),
    (dict(process_noise=-1e-3), "process_noise"),
    (dict(measurement_noise=float("nan")), "measurement_noise"),
    (dict(plant_substeps=0), "plant_substeps"),
])
def test_bad_configuration_is_named(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        SimConfig(**kwargs)


def test_bad_noise_and_seed():
    assert parse_noise("paper") == 1e-3 and parse_noise("none") == 0.0 and parse_noise("2e-4") == 2e-4
    for bad in ("-1", "loud", "inf"):
        with pytest.raises(ParameterError, match="noise"):
            parse_noise(bad)
    with pytest.raises(ParameterError, match="seed"):
        simulate(SimConfig(), seed=-1)
    with pytest.raises(ParameterError, match="dt"):
        GaitParams(dt=0.0)


def test_config_round_trips_through_the_record(t2_srukf_noisy):
    config = SimConfig.from_dict(t2_srukf_noisy.config)
    assert config == SimConfig(controller="t2flc", estimator="srukf", preset="calibrated")


def test_the_stage_loop_reads_the_plans_support_polygon_per_sample(monkeypatch):
    """A plan whose support polygon changes from sample to sample runs through the stage loop
    unchanged: the record's support, margin and believed margin are taken against each sample's
    polygon (eq. 3 by hand), and on the welded plant a true ZMP off sample k's polygon is a tip
    there, whatever the other samples' polygons."""
    import dataclasses

    import t2biped.loop.lockstep as lockstep
    from t2biped.gaits.paper_step import GaitParams

    config = SimConfig(controller="ctc", estimator="none", process_noise=0.0, measurement_noise=0.0,
                       gait=GaitParams(steps=1), stop_at_tip=True)
    base = simulate(config, 0)
    k_tip = 20
    assert (np.asarray(base["margin"])[:k_tip + 1] > 0).all()  # on its own, no tip up to k_tip
    model, plan = lockstep._setup(config.biped, config.gait_name, config.gait)
    zmp = np.asarray(base["zmp_true"])[:, 0]
    support = np.array(plan.support, dtype=float)
    support[::3, 0] -= 0.01                   # a wider heel every third sample: no tip from it
    support[k_tip] = [zmp[k_tip] + 1e-3, zmp[k_tip] + 0.05]  # sample k_tip: the ZMP 1 mm behind the heel
    narrowed = dataclasses.replace(plan, support=support)
    monkeypatch.setattr(lockstep, "_setup", lambda params, name, settings: (model, narrowed))
    rec = simulate(config, 0)
    n = len(rec["t"])
    assert n == k_tip + 1 and rec.meta["stopped_at_tip"] and summarize(rec)["first_tip_sample"] == k_tip
    np.testing.assert_array_equal(rec["zmp_true"], np.asarray(base["zmp_true"])[:n])  # same motion until then
    np.testing.assert_array_equal(rec["support"], support[:n])
    by_hand = np.minimum(support[:n, 1] - zmp[:n], zmp[:n] - support[:n, 0])
    np.testing.assert_allclose(rec["margin"], by_hand, rtol=0, atol=1e-15)
    zb = np.asarray(rec["zmp_believed"])[:, 0]
    np.testing.assert_allclose(rec["margin_believed"], np.minimum(support[:n, 1] - zb, zb - support[:n, 0]),
                               rtol=0, atol=1e-15)
    assert rec["margin"][k_tip] == pytest.approx(-1e-3, abs=1e-12)
