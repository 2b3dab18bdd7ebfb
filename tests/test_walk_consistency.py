"""Consistency built into the preview walk: NIS beside the NEES, and the filter's process noise
chosen from the runs' own NIS (``--filter-q auto``; docs/walking.md "Under noise")."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from t2biped.gaits.preview import PreviewGaitParams
from t2biped.walk_sensing import JointKF, WalkSensing, WalkSRUKF, _model, nees_band, nis

T = 0.025


def _linear_truth(rng, runs, steps, accel_std, R):
    """Truths that follow the filters' model exactly (x(0) ~ N(0, R)), and their measurements."""
    F, G, Q = _model(T, accel_std)
    LQ, LR = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    x = rng.normal(size=(runs, 14)) @ LR.T
    a = 3.0 * np.sin(np.arange(steps)[:, None] * 0.1 + np.arange(7))
    xs = [x]
    for k in range(steps - 1):
        x = x @ F.T + a[k] @ G.T + rng.normal(size=(runs, 14)) @ LQ.T
        xs.append(x)
    xs = np.stack(xs, 1)
    ys = xs + rng.normal(size=xs.shape) @ LR.T
    return xs, ys, a


def test_joint_kf_nis_on_a_linear_truth_is_in_its_monte_carlo_band():
    rng = np.random.default_rng(21)
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    accel, runs, steps = 4.0, 200, 60
    xs, ys, a = _linear_truth(rng, runs, steps, accel, R)
    e = np.zeros((runs, steps))
    for r in range(runs):
        kf = JointKF(R, np.zeros(14), R, T, accel)
        for k in range(steps):
            if k:
                kf.predict(a[k - 1])
            kf.update(ys[r, k])
            e[r, k] = nis(kf.innovation, kf.innovation_cov)
    # closed form: the innovation covariance is S = P^- + R, and in steady state P^- is the Riccati
    # solution, so S converges to P_inf + R
    F, G, Q = _model(T, accel)
    S_inf = solve_discrete_are(F.T, np.eye(14), Q, R) + R
    np.testing.assert_allclose(kf.innovation_cov, kf.P_prior + R, rtol=1e-12)
    kf = JointKF(R, np.zeros(14), R, T, accel)
    for k in range(3000):
        kf.predict(np.zeros(7))
        kf.update(np.zeros(14))
    np.testing.assert_allclose(kf.innovation_cov, S_inf, rtol=1e-8, atol=1e-14)
    # NIS ~ chi^2_14 per sample: the mean over the runs at fixed samples lies in chi^2(14 runs)/runs (99 %)
    lo, hi = nees_band(14, runs, level=0.99)
    for k in (0, 5, 30, steps - 1):
        assert lo < e[:, k].mean() < hi, (k, e[:, k].mean(), lo, hi)
    lo, hi = nees_band(14, runs * steps, level=0.999)
    assert lo < e.mean() < hi
    # the SRUKF's innovation and its covariance are the KF's on this linear model
    uf, kf = WalkSRUKF(R, np.zeros(14), R, T, accel), JointKF(R, np.zeros(14), R, T, accel)
    for k in range(1, 20):
        uf.predict(a[k - 1]), kf.predict(a[k - 1])
        uf.update(ys[0, k]), kf.update(ys[0, k])
        np.testing.assert_allclose(uf.innovation, kf.innovation, atol=1e-10)
        np.testing.assert_allclose(uf.innovation_cov, kf.innovation_cov, rtol=1e-8, atol=1e-14)
    # an overconfident filter (sigma_a 10 times too small) has a NIS far above the band
    bad = []
    for r in range(20):
        kf = JointKF(R, np.zeros(14), R, T, accel / 10)
        for k in range(1, steps):
            kf.predict(a[k - 1])
            kf.update(ys[r, k])
        bad.append(nis(kf.innovation, kf.innovation_cov))
    assert np.mean(bad) > nees_band(14, 20, level=0.99)[1]


def test_a_noisy_walk_records_its_nis_and_a_noise_free_one_does_not():
    from t2biped.gait import GaitParams
    from t2biped.preview_walk import format_walk, walk_preview
    from t2biped.sim import SimConfig, simulate

    c = SimConfig(gait_name="preview", controller="ctc", estimator="joint-kf", plant="mujoco",
                  gait=GaitParams(steps=1))
    rec = simulate(c, seed=3)
    w = rec.meta["walk"]
    n = rec.arrays["nis"]
    assert n.shape == rec.arrays["nees"].shape and np.all(np.isfinite(n)) and np.all(n >= 0)
    assert w["nis_dim"] == 14 and w["nis_band"] == w["nees_band"]
    assert w["nis_mean"] == pytest.approx(float(np.mean(n)))
    assert "NIS mean" in format_walk(w)
    r = walk_preview(PreviewGaitParams(steps=1), "mujoco")
    assert "nis" not in r.arrays and "nis_mean" not in r.summary
