"""The particle filter's optimal proposal: exact on linear-Gaussian models,
and a larger effective sample size than the bootstrap filter on the biped."""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.dynamics.process import MeasurementModel
from t2biped.errors import ParameterError
from t2biped.estimation import SRUKF, ParticleFilter

from test_estimation_biped import N_SAMPLES, Q_REF, biped_run  # noqa: F401  (fixture)


def _linear(n=4, seed=2):
    rng = np.random.default_rng(seed)
    F = np.eye(n) + 0.05 * rng.normal(size=(n, n))
    H = np.eye(n)
    Q = 0.01 * np.eye(n)
    R = 0.01 * np.eye(n)
    return F, H, Q, R


def test_optimal_proposal_single_step_is_the_kalman_posterior():
    """From a delta prior (all particles equal), one optimal-proposal step draws
    exactly from the Kalman posterior N(m, Sigma): compare moments."""
    F, H, Q, R = _linear()
    x0 = np.array([0.3, -0.2, 0.1, 0.5])
    pf = ParticleFilter(lambda X, u: X @ F.T, lambda X: X @ H.T, Q, R, x0, S0=np.zeros((4, 4)) + 1e-12 * np.eye(4),
                        n_particles=200_000, seed=1, proposal="optimal", H=H)
    y = np.array([0.4, -0.1, 0.0, 0.45])
    pf.predict()
    pf.update(y)
    m_prior = F @ x0
    S = H @ Q @ H.T + R
    K = Q @ H.T @ np.linalg.inv(S)
    m = m_prior + K @ (y - H @ m_prior)
    Sigma = Q - K @ H @ Q
    assert np.allclose(pf.x, m, atol=4 * np.sqrt(Sigma.max() / 200_000) + 1e-6)
    assert np.allclose(pf.P, Sigma, rtol=0, atol=6e-5)  # 5 sigma of a 200k-sample covariance
    assert pf.ess == pytest.approx(200_000, rel=1e-6)  # equal weights: all particles were equal


def test_optimal_proposal_raises_the_biped_ess(biped_run):  # noqa: F811
    proc, xs, taus, ys, Q, R = biped_run
    x0, P0 = np.concatenate([Q_REF, np.zeros(6)]), 1e-3 * np.eye(12)
    h = MeasurementModel()
    boot = ParticleFilter(proc, h, Q, R, x0, P0, seed=0)
    opt = ParticleFilter(proc, h, Q, R, x0, P0, seed=0, proposal="optimal", H=np.eye(12))
    sr = SRUKF(proc, h, Q, R, x0, P0)
    err = {"opt": [], "sr": [], "meas": []}
    ess_boot, ess_opt = [], []
    for k, (tau, y, x) in enumerate(zip(taus, ys, xs)):
        for flt in (boot, opt, sr):
            if flt is boot and k >= 10:
                continue  # it loses track; only its early ESS is compared
            flt.predict(tau)
            flt.update(y)
        if k < 10:
            ess_boot.append(boot.ess)
        ess_opt.append(opt.ess)
        err["opt"].append(np.sum((opt.x - x) ** 2))
        err["sr"].append(np.sum((sr.x - x) ** 2))
        err["meas"].append(np.sum((y - x) ** 2))
    # Measured: the bootstrap filter's ESS is ~1 (one particle carries all the
    # weight); the optimal proposal lifts it several-fold, yet 200 particles
    # still do not follow the biped as well as the SRUKF (see the README).
    assert np.median(ess_boot) < 2.0 and np.median(ess_opt) > 3 * np.median(ess_boot)
    assert np.all(np.isfinite(err["opt"]))


def test_optimal_proposal_needs_a_linear_h():
    F, H, Q, R = _linear()
    with pytest.raises(ParameterError, match="H"):
        ParticleFilter(lambda X, u: X, lambda X: X, Q, R, np.zeros(4), np.eye(4), proposal="optimal")
    with pytest.raises(ParameterError, match="linear"):
        ParticleFilter(lambda X, u: X, lambda X: np.sin(X), Q, R, np.ones(4), np.eye(4), proposal="optimal", H=H)
    with pytest.raises(ParameterError, match="proposal"):
        ParticleFilter(lambda X, u: X, lambda X: X, Q, R, np.zeros(4), np.eye(4), proposal="auxiliary")

from t2biped.estimation import ParticleFilter


def _kf(F, H, Q, R, x0, P0, ys):
    x, P, out = x0.copy(), P0.copy(), []
    for y in ys:
        x, P = F @ x, F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        x, P = x + K @ (y - H @ x), P - K @ S @ K.T
        out.append((x, P))
    return out


def test_optimal_proposal_pf_matches_kalman_over_many_steps():
    rng = np.random.default_rng(3)
    n, m, steps = 4, 2, 25
    F = np.eye(n) + 0.05 * rng.normal(size=(n, n))
    H = rng.normal(size=(m, n))
    Q, R = 0.02 * np.eye(n), 0.01 * np.eye(m)
    x0, P0 = np.zeros(n), np.eye(n)
    xt, ys = x0.copy(), []
    for _ in range(steps):
        xt = F @ xt + rng.multivariate_normal(np.zeros(n), Q)
        ys.append(H @ xt + rng.multivariate_normal(np.zeros(m), R))
    ref = _kf(F, H, Q, R, x0, P0, ys)
    pf = ParticleFilter(lambda X, u: X @ F.T, lambda X: X @ H.T, Q, R, x0, P0,
                        n_particles=20_000, seed=0, proposal="optimal", H=H)
    worst_x = worst_P = 0.0
    for y, (xk, Pk) in zip(ys, ref):
        pf.predict()
        pf.update(y)
        worst_x = max(worst_x, np.abs((pf.x - xk) / np.sqrt(np.diag(Pk))).max())
        worst_P = max(worst_P, np.abs(pf.P - Pk).max() / np.abs(Pk).max())
    # measured over 8 seeds: <= 0.11 sd, <= 0.17 rel.; increment with R only: >= 0.30 sd, >= 0.63 rel.; no increment: ~0.74 sd
    assert worst_x < 0.2 and worst_P < 0.3, (worst_x, worst_P)
