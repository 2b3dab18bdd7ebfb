"""Where the process noise enters, tipping as a fall, and the lockstep loop.

Each reading is checked against an independent re-integration of the saved
record (SciPy's DOP853 on Pinocchio's ABA), the torque reading's Q against a
Monte Carlo estimate of the covariance it claims to induce, and the tip flag
against a recount from the record's ZMP and sole.
"""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from t2biped.errors import ParameterError
from t2biped.experiments.stats import rate_ci
from t2biped.robot.model import stance_model
from t2biped.sim import SimConfig, simulate, simulate_many, summarize, torque_noise
from t2biped.robot.zmp import margin

MODEL = stance_model()
DATA = MODEL.createData()


def flow(x, tau, dt):
    """x after dt with tau held: DOP853 at tight tolerances (independent of our RK)."""
    def rhs(_, s):
        return np.concatenate([s[6:], pin.aba(MODEL, DATA, s[:6], s[6:], tau)])

    return solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]


@pytest.fixture(scope="module")
def runs():
    out = {}
    for reading in ("state", "model", "torque"):
        config = SimConfig(controller="t2flc", estimator="srukf", preset="calibrated", process_noise_on=reading)
        out[reading] = simulate(config, 5)
    return out


def test_model_reading_truth_is_the_noise_free_flow(runs):
    rec = runs["model"]
    dt = rec.meta["dt"]
    assert np.all(rec["w_state"] == 0) and np.all(rec["tau_disturbance"] == 0)
    for k in range(0, rec.n_samples - 1, 4):
        expected = flow(rec["x_true"][k], rec["tau"][k], dt)
        np.testing.assert_allclose(rec["x_true"][k + 1], expected, atol=1e-8)


def test_state_reading_residual_is_the_recorded_kick(runs):
    rec = runs["state"]
    dt = rec.meta["dt"]
    for k in range(0, rec.n_samples - 1, 4):
        residual = rec["x_true"][k + 1] - flow(rec["x_true"][k], rec["tau"][k], dt)
        np.testing.assert_allclose(residual, rec["w_state"][k], atol=1e-7)  # the plant DP5 x 4: < 5e-8 rad/s
        assert np.linalg.norm(residual) > 1e-3  # the kick is the paper's 0.032 per component


def test_torque_reading_residual_is_explained_by_a_torque(runs):
    rec = runs["torque"]
    dt = rec.meta["dt"]
    sigma = np.asarray(rec.meta["torque_noise_std"])
    assert np.all(sigma > 0)
    np.testing.assert_allclose(rec["tau_disturbance"].std(axis=0) / sigma, 1.0, atol=0.5)
    for k in range(0, rec.n_samples - 1, 4):
        applied = rec["tau"][k] + rec["tau_disturbance"][k]
        np.testing.assert_allclose(rec["x_true"][k + 1], flow(rec["x_true"][k], applied, dt), atol=1e-8)
        # ... and the commanded torque alone does not explain it
        assert np.abs(rec["x_true"][k + 1] - flow(rec["x_true"][k], rec["tau"][k], dt)).max() > 1e-4


def test_torque_reading_q_is_the_induced_covariance():
    config = SimConfig(process_noise_on="torque")
    x0 = np.concatenate([[0.05, -0.4, 0.35, -0.3, 0.6, -0.3], np.zeros(6)])
    tau0 = pin.rnea(MODEL, DATA, x0[:6], np.zeros(6), np.zeros(6))
    sigma, Q = torque_noise(config, MODEL, x0, tau0)
    # sigma_j = sqrt(1e-3) M_jj / T
    M = pin.crba(MODEL, DATA, x0[:6])
    np.testing.assert_allclose(sigma, np.sqrt(1e-3) * np.diag(M) / config.gait.dt, rtol=1e-12)
    rng = np.random.default_rng(1)
    n = 4000
    from t2biped.dynamics.process import BipedProcess

    f = BipedProcess(MODEL, dt=config.gait.dt)
    dtau = rng.standard_normal((n, 6)) * sigma
    X = f(np.repeat(x0[None], n, axis=0), tau0 + dtau)
    empirical = np.cov(X.T)
    scale = np.sqrt(np.outer(np.diag(Q), np.diag(Q)))
    # Monte Carlo error of a covariance ~ sqrt(2/n) ~ 2%; linearization error smaller
    assert np.max(np.abs(empirical - Q) / scale) < 0.1
    np.testing.assert_allclose(np.diag(empirical), np.diag(Q), rtol=0.08)


def test_tip_flags_recount_from_the_record(runs):
    for rec in runs.values():
        s = summarize(rec)
        m = margin(rec["zmp_true"][:, 0], rec.meta["heel_x"], rec.meta["toe_x"])
        outside = np.flatnonzero(m < 0)
        assert s["tipped"] == bool(outside.size)
        assert s["first_tip_sample"] == (int(outside[0]) if outside.size else -1)
        assert s["fell"] == s["tipped"]  # rigid plant: a tip is a fall
        assert s["fall_time"] == (float(rec["t"][outside[0]]) if outside.size else -1.0)


def test_noise_free_calibrated_walk_does_not_tip_but_the_paper_preset_does():
    calibrated = summarize(simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0)))
    assert not calibrated["tipped"] and calibrated["first_tip_sample"] == -1 and not calibrated["fell"]
    paper = summarize(simulate(SimConfig(preset="paper", process_noise=0, measurement_noise=0)))
    assert paper["tipped"] and paper["fell"]


def test_swing_clearance_is_the_swing_soles_lowest_point(runs):
    from t2biped.robot.model import landmarks

    rec = runs["model"]
    heights = [min(landmarks(MODEL, DATA, x[:6])["swing_heel"][2], landmarks(MODEL, DATA, x[:6])["swing_toe"][2])
               for x in rec["x_true"]]
    assert summarize(rec)["min_swing_clearance"] == pytest.approx(min(heights), abs=1e-15)
    assert min(heights) < 0.005  # the swing foot starts on the ground (lift-off)


def test_physical_fall_stops_the_run_cleanly():
    rec = simulate(SimConfig(controller="pid", estimator="none", process_noise_on="state"), 0)
    s = summarize(rec)
    assert s["physical_fall"] and s["fell"] and not s["completed"]
    assert rec.n_samples < 41 and s["fall_time"] >= 0
    assert rec["ground_force"][-1, 2] <= 0 < rec["ground_force"][0, 2]
    assert np.all(np.isfinite(rec["x_true"]))


@pytest.mark.parametrize("reading", ["state", "model", "torque"])
def test_lockstep_equals_one_run_at_a_time_bit_for_bit(reading):
    config = SimConfig(controller="t2flc", estimator="srukf", preset="paper", process_noise_on=reading)
    seeds = [3, 0, 7]
    batch = simulate_many(config, seeds)
    for seed, rec in zip(seeds, batch):
        alone = simulate(config, seed)
        assert rec.seed == seed
        for name in alone.names:
            np.testing.assert_array_equal(rec[name], alone[name], err_msg=name)


def test_lockstep_masks_a_fallen_run_and_keeps_the_others():
    config = SimConfig(controller="pid", estimator="none", process_noise_on="state")
    many = simulate_many(config, [0, 1, 2])
    for seed, rec in zip([0, 1, 2], many):
        alone = simulate(config, seed)
        assert rec.n_samples == alone.n_samples
        np.testing.assert_array_equal(rec["x_true"], alone["x_true"])


def test_common_random_numbers_across_readings(runs):
    np.testing.assert_array_equal(runs["model"]["y_meas"][0] - runs["model"]["x_true"][0],
                                  runs["state"]["y_meas"][0] - runs["state"]["x_true"][0])


def test_deterministic_property():
    assert SimConfig(process_noise=0, measurement_noise=0).deterministic
    assert SimConfig(process_noise_on="model", measurement_noise=0).deterministic  # w only in Q
    assert not SimConfig(process_noise_on="state", measurement_noise=0).deterministic
    assert not SimConfig(estimator="pf", process_noise=0, measurement_noise=0).deterministic


@pytest.mark.parametrize("field,value", [("process_noise_on", "plant"), ("plant", "bullet"),
                                         ("n_particles", 1), ("pid", None), ("filter_process_noise", -1.0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ParameterError, match=field.split("_")[0]):
        SimConfig(**{field: value})


def test_filter_q_matched_to_a_deterministic_plant_keeps_the_noise_free_margin():
    noisy = SimConfig(preset="calibrated", process_noise_on="model", filter_process_noise=1e-9)
    s = summarize(simulate(noisy, 0))
    clean = summarize(simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0)))
    assert s["mzsm"] == pytest.approx(clean["mzsm"], abs=2e-3)


def test_wilson_interval_closed_form():
    ci = rate_ci(0, 20)
    assert ci.low == 0.0 and ci.high == pytest.approx(0.16113, abs=1e-4)  # 3.84 / 23.84
    ci = rate_ci(5, 10)
    assert ci.rate == 0.5 and (ci.low + ci.high) / 2 == pytest.approx(0.5)
    assert ci.low == pytest.approx(0.2366, abs=1e-4)
    with pytest.raises(ValueError):
        rate_ci(3, 2)
