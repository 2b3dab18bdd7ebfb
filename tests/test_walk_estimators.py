"""The project's UKF, EKF and particle filter through the preview walk (t2biped.walk.sensing.WalkFilter)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from t2biped.errors import ParameterError
from t2biped.walk.sensing import (
    PF_PARTICLES,
    WALK_ESTIMATORS,
    JointKF,
    WalkSensing,
    _model,
    make_walk_estimator,
    mirror_channels,
)

T = 0.025


def _linear_truth(rng, steps, accel_std, R, P0, relabel_at=()):
    """A truth that follows the filters' model exactly (x(0) ~ N(0, P0), relabelled by the mirror map
    at ``relabel_at`` as the filters are), its inputs and its measurements."""
    F, G, Q = _model(T, accel_std)
    LQ, LR = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    x = np.linalg.cholesky(P0) @ rng.normal(size=14)
    a = 3.0 * np.sin(np.arange(steps)[:, None] * 0.1 + np.arange(7))
    xs = [x]
    for k in range(1, steps):
        x = F @ x + G @ a[k - 1] + LQ @ rng.normal(size=14)
        if k in relabel_at:
            x = mirror_channels(x)
        xs.append(x)
    xs = np.array(xs)
    return xs, xs + rng.normal(size=xs.shape) @ LR.T, a


def _run(f, ys, a, relabel_at=(), accel=None):
    xs, Ps = [], []
    f.update(ys[0])
    xs.append(f.x), Ps.append(f.P)
    for k in range(1, len(ys)):
        f.predict(a[k - 1], None if accel is None else accel[k - 1])
        if k in relabel_at:
            f.relabel()
        f.update(ys[k])
        xs.append(f.x), Ps.append(f.P)
    return np.array(xs), np.array(Ps)


def test_the_walk_takes_the_registry_estimators():
    from t2biped.loop.registry import ESTIMATOR_KINDS
    assert set(WALK_ESTIMATORS) == {"none", "joint-kf", "srukf", "ukf", "ekf", "pf"}
    assert all(ESTIMATOR_KINDS[e].walk for e in WALK_ESTIMATORS)
    R = np.eye(14) * 1e-3
    with pytest.raises(ParameterError, match="estimator must be one of"):
        make_walk_estimator("pf-optimal", R, np.zeros(14), R, T, 4.0)


@pytest.mark.parametrize("name", ["ukf", "ekf", "srukf"])
def test_gaussian_filters_are_the_kalman_filter_on_the_walk_model(name):
    """On a linear Gaussian model the UKF (alpha 1, beta 2, kappa 0: its sigma points reproduce the mean
    and covariance of a linear map exactly) and the EKF (exact Jacobians F, I) are the Kalman filter:
    they differ by rounding only, a few ulps of the covariance's size per step, amplified by the
    condition number of S = P + R (< 1e3 here): 1e-9 on the states (~1) and relative 1e-7 on P."""
    rng = np.random.default_rng(4)
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    xs, ys, a = _linear_truth(rng, 60, 4.0, R, R, (25, 40))
    accel = [np.full(7, 4.0) if not 20 <= k < 30 else np.linspace(2, 16, 7) for k in range(60)]
    kf = JointKF(R, np.zeros(14), R, T, 4.0)
    uf = make_walk_estimator(name, R, np.zeros(14), R, T, 4.0)
    xk, Pk = _run(kf, ys, a, (25, 40), accel)
    xu, Pu = _run(uf, ys, a, (25, 40), accel)
    np.testing.assert_allclose(xu, xk, atol=1e-9)
    np.testing.assert_allclose(Pu, Pk, rtol=1e-7, atol=1e-13)
    # the NIS read-outs are the same innovation and covariance
    np.testing.assert_allclose(uf.innovation, kf.innovation, atol=1e-9)
    np.testing.assert_allclose(uf.innovation_cov, kf.innovation_cov, rtol=1e-7, atol=1e-13)


def test_fixed_q_variance_is_q_times_the_identity():
    R = np.eye(14) * 1e-3
    for name in ("joint-kf", "srukf", "ekf"):
        f = make_walk_estimator(name, R, np.zeros(14), R, T, 4.0, q_variance=1e-3)
        f.predict(np.zeros(7), 16.0)  # a hold's sigma_a does not move a fixed Q
        np.testing.assert_array_equal(f.Q, 1e-3 * np.eye(14))


def test_particle_filter_tracks_the_kalman_filter_within_its_monte_carlo_error():
    """The walk's particle filter (optimal proposal, PF_PARTICLES particles, the walk's P(0)) against the
    Kalman filter on the same data. Its mean is a Monte Carlo estimate of the KF's posterior mean, with
    an error of covariance about P / N_eff at one step; but the angles are nearly deterministic
    (Q_angle = sigma_a^2 T^4 / 3 = 2e-6 rad^2) and resampling leaves their particle cloud impoverished,
    so the error carries over and grows (measured: N (x_pf - x_kf)^T P^-1 (x_pf - x_kf) from ~17 at the
    start, ~chi^2_14, to ~1500 after 80 samples). The bound tested is the one that matters for the
    walk: the PF's disagreement with the KF stays below the KF's own uncertainty, g = (x_pf -
    x_kf)^T P^-1 (x_pf - x_kf) with mean < 14 / 4 (an rms half a posterior std per state) and no
    sample above 14; a PF that had lost the track would give g >> 14."""
    rng = np.random.default_rng(9)
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    P0 = WalkSensing().initial_std ** 2 * np.eye(14)   # the walk's start
    xs, ys, a = _linear_truth(rng, 80, 4.0, R, P0, (30, 60))
    kf = JointKF(R, np.zeros(14), P0, T, 4.0)
    xk, Pk = _run(kf, ys, a, (30, 60))
    pf = make_walk_estimator("pf", R, np.zeros(14), P0, T, 4.0, seed=3)
    xp, Pp = _run(pf, ys, a, (30, 60))
    d = np.array([PF_PARTICLES * (xp[k] - xk[k]) @ np.linalg.solve(Pk[k], xp[k] - xk[k]) for k in range(len(xk))])
    g = d / PF_PARTICLES
    assert g.mean() < 14 / 4, g.mean()
    assert g.max() < 14, g.max()
    assert d[:5].mean() < chi2.ppf(0.999, 14) * 2  # at the start the one-step Monte Carlo error, N_eff >= N / 2
    # its covariance is the KF's within the sampling error of a covariance from N_eff >= N / 2 samples
    rel = np.abs(np.diagonal(Pp, axis1=1, axis2=2) / np.diagonal(Pk, axis1=1, axis2=2) - 1)
    assert np.median(rel) < 3 * np.sqrt(2 / (PF_PARTICLES / 2)), np.median(rel)
    # same seed, same numbers; another seed, others
    xp2, _ = _run(make_walk_estimator("pf", R, np.zeros(14), P0, T, 4.0, seed=3), ys, a, (30, 60))
    np.testing.assert_array_equal(xp2, xp)
    xp3, _ = _run(make_walk_estimator("pf", R, np.zeros(14), P0, T, 4.0, seed=4), ys, a, (30, 60))
    assert not np.array_equal(xp3, xp)


def test_relabel_of_the_wrapped_filters_is_the_mirror_map():
    R = np.eye(14) * 1e-3
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=14)
    for name in ("ukf", "ekf", "pf"):
        f = make_walk_estimator(name, R, x0, R, T, 4.0, seed=0)
        # the particle filter's estimate is its particles' mean (x0 itself only before any step)
        before = f.filter.weights @ f.filter.particles if name == "pf" else f.x
        f.relabel()
        np.testing.assert_allclose(f.x, mirror_channels(before), atol=1e-12)


@pytest.mark.parametrize("estimator", ["ukf", "ekf", "pf"])
def test_the_cli_walks_with_each_new_estimator(estimator, tmp_path, capsys):
    from t2biped.cli import main

    rc = main(["run", "--gait", "preview", "--plant", "mujoco", "--controller", "ctc", "--estimator", estimator,
               "--noise", "paper", "--steps", "1", "--seed", "2", "--out", str(tmp_path / "r.npz")])
    out = capsys.readouterr().out
    assert rc == 0, out
    from t2biped.loop.registry import estimator_kind

    assert f"on {estimator_kind(estimator).text}" in out and "NEES (consistency" in out
    assert "verdict: WALKED 1 OF 1 STEPS" in out
