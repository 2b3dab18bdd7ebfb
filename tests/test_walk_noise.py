"""The preview walk under noise: the trunk IMU, the base from the stance leg, the walk's
filters and their consistency (docs/walking.md "Under noise")."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.stats import chi2

from t2biped.control.whole_body import walker_model
from t2biped.errors import ParameterError
from t2biped.gaits.preview import PreviewGaitParams
from t2biped.walk.sensing import (
    N_CHANNELS,
    JointKF,
    WalkSensing,
    WalkSensors,
    WalkSRUKF,
    _model,
    channel_accel,
    channels_of_walker,
    mirror_channels,
    nees,
    nees_band,
    walker_of_channels,
)

T = 0.025


def test_imu_and_joint_noise_have_their_parameters():
    s = WalkSensing(imu_pitch_std=3e-3, imu_gyro_std=7e-3)
    sensors = WalkSensors(1e-3, s, np.random.default_rng(5))
    n = 20000
    Y = np.array([sensors.measure(np.zeros(2 * N_CHANNELS)) for _ in range(n)])
    want = np.array([np.sqrt(1e-3)] * 6 + [3e-3] + [np.sqrt(1e-3)] * 6 + [7e-3])
    np.testing.assert_allclose(sensors.std, want)
    # (n - 1) s^2 / sigma^2 ~ chi^2(n - 1) per channel; 14 channels at 99.9 % two-sided each
    stat = (n - 1) * Y.var(axis=0, ddof=1) / want ** 2
    lo, hi = chi2.ppf([5e-4, 1 - 5e-4], n - 1)
    assert np.all((stat > lo) & (stat < hi)), stat / (n - 1)
    # the means are zero (z-test at 99.9 %) and the channels are uncorrelated
    assert np.all(np.abs(Y.mean(0)) / (want / np.sqrt(n)) < 3.3)
    C = np.corrcoef(Y.T)
    assert np.max(np.abs(C - np.eye(14))) < 4.5 / np.sqrt(n)
    with pytest.raises(ParameterError, match="imu_gyro_std"):
        WalkSensing(imu_gyro_std=0.0)
    assert WalkSensing(filter_accel_std=6, filter_accel_std_double=16).accel_std(True) == 16
    assert WalkSensing(filter_accel_std=6).accel_std(True) == 6


def test_channels_are_the_trunk_pitch_and_the_base_comes_back_from_the_stance_ankle():
    m = walker_model()
    d = m.createData()
    h = 0.02
    rng = np.random.default_rng(2)
    trunk = m.getFrameId("trunk")
    for _ in range(5):
        q, v = rng.uniform(-0.4, 0.4, 9), rng.uniform(-1, 1, 9)
        v[:2] = -h * v[2] * np.array([np.cos(q[2]), -np.sin(q[2])])   # the stance ankle at rest ...
        pin.forwardKinematics(m, d, q, v)
        ankle_v = pin.getVelocity(m, d, m.getJointId("stance_ankle"), pin.LOCAL_WORLD_ALIGNED).linear
        np.testing.assert_allclose(ankle_v[[0, 2]], 0.0, atol=1e-12)      # ... as Pinocchio sees it
        pin.updateFramePlacements(m, d)
        x = channels_of_walker(q, v)
        R = d.oMf[trunk].rotation
        assert x[6] == pytest.approx(np.arctan2(R[0, 2], R[0, 0]), abs=1e-12)
        w = pin.getFrameVelocity(m, d, trunk, pin.LOCAL_WORLD_ALIGNED).angular[1]
        assert x[13] == pytest.approx(w, abs=1e-12)
        ankle = d.oMi[m.getJointId("stance_ankle")].translation[[0, 2]]
        q2, v2 = walker_of_channels(x, ankle, h)
        np.testing.assert_allclose(q2, q, atol=1e-12)
        np.testing.assert_allclose(v2, v, atol=1e-12)
        a = rng.normal(size=9)
        assert channel_accel(a)[6] == pytest.approx(a[2] + a[3:6].sum())
    # the exchange: joints -q reversed, the trunk pitch (absolute) kept
    x = rng.normal(size=14)
    y = mirror_channels(x)
    np.testing.assert_array_equal(y[:6], -x[5::-1])
    np.testing.assert_array_equal(y[7:13], -x[12:6:-1])
    assert (y[6], y[13]) == (x[6], x[13])


def _linear_truth(rng, runs, steps, accel_std, R):
    """Truths that follow the filters' model exactly, and their measurements."""
    F, G, Q = _model(T, accel_std)
    LQ, LR = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    x = np.zeros((runs, 14)) + rng.normal(0, 1, (runs, 14)) @ LR.T   # x(0) ~ N(y0, R) about each y0 below
    a = 3.0 * np.sin(np.arange(steps)[:, None] * 0.1 + np.arange(7))  # the commanded acceleration
    xs = [x]
    for k in range(steps - 1):
        x = x @ F.T + a[k] @ G.T + rng.normal(size=(runs, 14)) @ LQ.T
        xs.append(x)
    xs = np.stack(xs, 1)                                               # (runs, steps, 14)
    ys = xs + rng.normal(size=xs.shape) @ LR.T
    ys[:, 0] = 0.0                                                     # y0 = 0: x(0) ~ N(y0, R) as P(0) = R
    return xs, ys, a


def test_joint_kf_nees_on_a_linear_truth_matches_its_closed_form():
    from scipy.linalg import solve_discrete_are

    rng = np.random.default_rng(11)
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    accel = 4.0
    runs, steps = 200, 60
    xs, ys, a = _linear_truth(rng, runs, steps, accel, R)
    e = np.zeros((runs, steps))
    P_last = None
    for r in range(runs):
        kf = JointKF(R, np.zeros(14), R, T, accel)
        e[r, 0] = nees(xs[r, 0], kf.x, kf.P)
        for k in range(1, steps):
            kf.predict(a[k - 1])
            kf.update(ys[r, k])
            e[r, k] = nees(xs[r, k], kf.x, kf.P)
    # closed form: the prior covariance converges to the Riccati solution (P does not depend on data)
    kf = JointKF(R, np.zeros(14), R, T, accel)
    for k in range(3000):
        kf.predict(np.zeros(7))
        kf.update(np.zeros(14))
    F, G, Q = _model(T, accel)
    P_inf = solve_discrete_are(F.T, np.eye(14), Q, R)
    np.testing.assert_allclose(kf.P_prior, P_inf, rtol=1e-8, atol=1e-14)
    # the Monte Carlo NEES at fixed samples lies in the chi^2(14 runs)/runs band (99 %); over all
    # samples the band is missed about 1 % of the time by chance, so test a few fixed samples
    lo, hi = nees_band(14, runs, level=0.99)
    for k in (0, 5, 30, steps - 1):
        assert lo < e[:, k].mean() < hi, (k, e[:, k].mean(), lo, hi)
    # an overconfident filter (Q 100 times too small) is caught by the same test
    bad = []
    for r in range(40):
        kf = JointKF(R, np.zeros(14), R, T, accel / 10)
        for k in range(1, steps):
            kf.predict(a[k - 1])
            kf.update(ys[r, k])
        bad.append(nees(xs[r, -1], kf.x, kf.P))
    assert np.mean(bad) > nees_band(14, 40, level=0.99)[1]


def test_srukf_on_the_walk_model_is_the_joint_kf():
    rng = np.random.default_rng(3)
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    xs, ys, a = _linear_truth(rng, 1, 40, 4.0, R)
    kf, uf = JointKF(R, np.zeros(14), R, T, 4.0), WalkSRUKF(R, np.zeros(14), R, T, 4.0)
    for k in range(1, 40):
        sa = 16.0 if 10 <= k < 15 else 4.0  # a double support's own sigma_a (WalkSensing.filter_accel_std_double)
        kf.predict(a[k - 1], sa)
        uf.predict(a[k - 1], sa)
        np.testing.assert_array_equal(kf.Q, _model(T, sa)[2])
        np.testing.assert_allclose(uf.x_prior, kf.x_prior, atol=1e-10)
        if k == 20:
            kf.relabel()
            uf.relabel()
        kf.update(ys[0, k])
        uf.update(ys[0, k])
        np.testing.assert_allclose(uf.x, kf.x, atol=1e-10)
        np.testing.assert_allclose(uf.P, kf.P, atol=1e-12, rtol=1e-8)


@pytest.mark.parametrize("estimator", ["none", "joint-kf", "srukf"])
def test_a_noisy_walk_runs_and_is_deterministic(estimator):
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig, simulate

    c = SimConfig(gait_name="preview", controller="ctc", estimator=estimator, plant="mujoco",
                  gait=GaitParams(steps=2), noise_floor=1e-9)
    r1, r2, r3 = simulate(c, seed=7), simulate(c, seed=7), simulate(c, seed=8)
    assert r1.arrays.keys() == r2.arrays.keys()
    for k in r1.arrays:
        np.testing.assert_array_equal(r1.arrays[k], r2.arrays[k])
    assert not np.array_equal(r1.arrays["y_meas"], r3.arrays["y_meas"])
    w = r1.meta["walk"]
    assert w["estimator"] == estimator and w["nees_dim"] == 14
    from t2biped.walk.loop import format_walk
    assert f"estimator {estimator}" in format_walk(w) and "NEES mean" in format_walk(w)
    # the measurement differs from the truth by the paper's noise
    err = r1.arrays["chan_meas"] - r1.arrays["chan_true"]
    assert 0.01 < np.std(err[:, :6]) < 0.06
    if estimator != "none":
        assert w["steps_walked"] == 2
        assert w["min_margin_single"] > 0.01
        assert np.std(r1.arrays["chan_est"][:, :6] - r1.arrays["chan_true"][:, :6]) < 0.5 * np.std(err[:, :6])


def test_noise_free_walk_is_unchanged():
    """The true-state walk (measurement_noise None, or a SimConfig with no noise and 'none') is
    issue 21's, to the last bit: numbers of that code on this walk."""
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig, simulate
    from t2biped.walk.loop import walk_preview

    r = walk_preview(PreviewGaitParams(steps=2), "mujoco")
    assert "nees" not in r.arrays and "estimator" not in r.summary
    # issue 21's code on this walk gave 0.04233050846020525 and 11.225696426381766 (the same
    # operations in the same order; the tolerance is for another BLAS, not for a change)
    assert r.summary["min_margin_single"] == pytest.approx(0.04233050846020525, rel=1e-9)
    assert float(np.sum(r.arrays["q"])) == pytest.approx(11.225696426381766, rel=1e-9)
    c = SimConfig(gait_name="preview", controller="ctc", estimator="none", plant="mujoco",
                  gait=GaitParams(steps=2), process_noise=0.0, measurement_noise=0.0)
    rec = simulate(c, seed=1)
    np.testing.assert_array_equal(rec.arrays["x_est"], rec.arrays["x_true"])
    np.testing.assert_array_equal(rec.arrays["q_walker"], r.arrays["q"])


def test_config_refuses_what_the_walk_does_not_do():
    from t2biped.sim import SimConfig

    with pytest.raises(ParameterError, match="readings"):
        SimConfig(gait_name="preview", controller="ctc", estimator="none", process_noise_on="state")
    with pytest.raises(ParameterError, match="preview walk only"):
        SimConfig(estimator="joint-kf")
    SimConfig(gait_name="preview", controller="ctc", estimator="ukf")  # the walk takes the UKF now
    with pytest.raises(ParameterError, match="estimator"):
        SimConfig(gait_name="preview", controller="ctc", estimator="pf-optimal")
