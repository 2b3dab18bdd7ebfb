"""Positive semi-definite Q and P0 (issue 25), and Q, R read-only with setters.

Oracles: filterpy's UKF on the same singular Q (it never factors Q), the UKF
(full covariance, no root of Q), and the exact Kalman filter on a linear model.
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from t2biped.errors import ParameterError
from t2biped.estimation import EKF, SRUKF, UKF, ParticleFilter
from t2biped.estimation.base import as_covariance, psd_sqrt, psd_tolerance

EPS = np.finfo(float).eps
DT = 0.1
F_CV = np.array([[1.0, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1]])
H_CV = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
Q_CV = np.kron(np.eye(2), Q_discrete_white_noise(2, dt=DT, var=0.02))   # rank 2 of 4


def f_cv(X, u):
    return X @ F_CV.T


def h_cv(X):
    return X @ H_CV.T


def _zs(n=30, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    return np.column_stack([t + 0.3 * rng.standard_normal(n), 2 * t + 0.3 * rng.standard_normal(n)])


def _kalman(x, P, zs, R):
    out = []
    for z in zs:
        x, P = F_CV @ x, F_CV @ P @ F_CV.T + Q_CV
        S = H_CV @ P @ H_CV.T + R
        K = np.linalg.solve(S, H_CV @ P).T
        x, P = x + K @ (z - H_CV @ x), P - K @ S @ K.T
        out.append((x, P))
    return out


def test_q_discrete_white_noise_is_singular_and_accepted():
    lam = np.linalg.eigvalsh(Q_CV)
    assert abs(lam.min()) <= psd_tolerance(lam)      # rank-deficient to rounding
    Qs, L = as_covariance(Q_CV, 4, "Q")
    np.testing.assert_allclose(L @ L.T, Q_CV, rtol=0, atol=10 * 4 * EPS * np.abs(lam).max())
    assert np.allclose(np.triu(L, 1), 0) and (np.diagonal(L) >= 0).all()


@pytest.mark.parametrize("alpha", [1.0, 1e-3])
def test_srukf_equals_ukf_and_exact_kf_on_singular_q(alpha):
    R = 0.09 * np.eye(2)
    x0, P0 = np.zeros(4), np.diag([1.0, 0.5, 1.0, 0.5])
    sr, uk = SRUKF(f_cv, h_cv, Q_CV, R, x0, P0, alpha=alpha), UKF(f_cv, h_cv, Q_CV, R, x0, P0, alpha=alpha)
    ek = EKF(f_cv, h_cv, Q_CV, R, x0, P0, F_jac=lambda x, u: F_CV, H_jac=lambda x: H_CV)
    exact = _kalman(x0, P0, _zs(), R)
    # rounding of the unscented mean: ~eps/alpha^2 relative (sigma_points.py); 1e-9 at 1e-3
    tol = 1e-12 if alpha == 1.0 else 1e-8
    for z, (xk, Pk) in zip(_zs(), exact):
        for flt in (sr, uk, ek):
            flt.predict()
            flt.update(z)
        scale_x, scale_P = np.abs(xk).max(), np.abs(Pk).max()
        for flt in (sr, uk):
            assert np.abs(flt.x - xk).max() <= tol * scale_x
            assert np.abs(flt.P - Pk).max() <= tol * scale_P
        assert np.abs(ek.x - xk).max() <= 1e-12 * scale_x
        assert np.abs(sr.x - uk.x).max() <= tol * scale_x
    assert sr.n_recoveries == uk.n_recoveries == 0


def test_ukf_matches_filterpy_on_singular_q():
    R = 0.09 * np.eye(2)
    x0, P0 = np.zeros(4), np.diag([1.0, 0.5, 1.0, 0.5])
    pts = MerweScaledSigmaPoints(4, alpha=0.1, beta=2.0, kappa=-1.0)
    fp = UnscentedKalmanFilter(4, 2, DT, lambda x: H_CV @ x, lambda x, dt: F_CV @ x, pts)   # hx, fx
    fp.x, fp.P, fp.Q, fp.R = x0.copy(), P0.copy(), Q_CV.copy(), R.copy()
    ours = [cls(f_cv, h_cv, Q_CV, R, x0, P0, alpha=0.1, kappa=-1.0) for cls in (UKF, SRUKF)]
    worst = 0.0
    for z in _zs():
        fp.predict()
        fp.update(z)
        for flt in ours:
            flt.predict()
            flt.update(z)
            worst = max(worst, np.abs(flt.x - fp.x).max() / np.abs(fp.x).max(),
                        np.abs(flt.P - fp.P).max() / np.abs(fp.P).max())
    assert worst < 1e-8, worst


def test_singular_p0_needs_no_jitter():
    """P0 with an exactly known direction: SRUKF, UKF and the exact KF agree."""
    P0 = np.diag([1.0, 0.0, 1.0, 0.0])
    R = 0.09 * np.eye(2)
    sr = SRUKF(f_cv, h_cv, Q_CV, R, np.zeros(4), P0)
    uk = UKF(f_cv, h_cv, Q_CV, R, np.zeros(4), P0)
    assert np.array_equal(sr.P, P0)
    for z, (xk, Pk) in zip(_zs(10), _kalman(np.zeros(4), P0, _zs(10), R)):
        for flt in (sr, uk):
            flt.predict()
            flt.update(z)
            np.testing.assert_allclose(flt.x, xk, rtol=0, atol=1e-12 * np.abs(xk).max())
            np.testing.assert_allclose(flt.P, Pk, rtol=0, atol=1e-12 * np.abs(Pk).max())
    assert uk.n_recoveries == 0


def test_indefinite_beyond_rounding_is_refused_naming_the_eigenvalue():
    M = Q_CV.copy()
    lam_max = np.abs(np.linalg.eigvalsh(M)).max()
    tiny = M - 2.0 * EPS * lam_max * np.eye(4)               # within rounding: accepted
    as_covariance(tiny, 4, "Q")
    bad = M - 1e-9 * np.eye(4)
    with pytest.raises(ParameterError, match=r"Q is not positive semi-definite \(smallest eigenvalue -1e-09"):
        SRUKF(f_cv, h_cv, bad, np.eye(2), np.zeros(4), np.eye(4))
    with pytest.raises(ParameterError, match="R is not positive definite"):
        UKF(f_cv, h_cv, Q_CV, np.diag([1.0, 0.0]), np.zeros(4), np.eye(4))


def test_psd_sqrt_rank_and_reconstruction():
    rng = np.random.default_rng(2)
    G = rng.standard_normal((6, 3))
    M = G @ G.T
    L = psd_sqrt(M)
    np.testing.assert_allclose(L @ L.T, M, rtol=0, atol=100 * EPS * np.linalg.norm(M, 2))
    assert np.sum(np.abs(np.diagonal(L)) > 1e-8 * np.abs(L).max()) == 3


def test_particle_filter_accepts_singular_q():
    pf = ParticleFilter(f_cv, h_cv, Q_CV, 0.09 * np.eye(2), np.zeros(4), np.eye(4), n_particles=200, seed=1)
    pf.predict()
    pf.update(_zs(1)[0])
    assert np.isfinite(pf.x).all()


# --- Q and R: read-only read-outs, setters that refresh the roots -------------------------

def _scalar_filters():
    f = lambda X, u: X
    h = lambda X: X
    return [cls(f, h, np.eye(1), np.eye(1), np.zeros(1), np.eye(1)) for cls in (UKF, SRUKF, EKF)]


def test_item_edit_of_q_or_r_raises_in_every_filter():
    """The issue's reproduction: ``flt.R[0, 0] = 100`` used to change the UKF and
    EKF and be silently ignored by the SRUKF's cached root. Now it raises."""
    for flt in _scalar_filters() + [ParticleFilter(lambda X, u: X, lambda X: X, np.eye(1), np.eye(1),
                                                   np.zeros(1), np.eye(1), n_particles=10, seed=0)]:
        with pytest.raises(ValueError, match="read-only"):
            flt.R[0, 0] = 100.0
        with pytest.raises(ValueError, match="read-only"):
            flt.Q[0, 0] = 0.0


@pytest.mark.parametrize("value", [[[100.0]], 100.0])
def test_assigned_r_reaches_every_filter(value):
    """Q = I, R = 100, x0 = 0, P0 = I, one predict and update(1): x = 2 / 102 in all three."""
    flts = _scalar_filters()
    for flt in flts:
        flt.R = value
        flt.predict()
        flt.update([1.0])
        assert flt.x[0] == pytest.approx(2.0 / 102.0, rel=1e-14)


def test_assigned_q_reaches_the_srukf_root():
    flts = _scalar_filters()
    for flt in flts:
        flt.Q = 0.0                                  # PSD: accepted, and the SRUKF's root refreshed
        flt.predict()
        flt.update([1.0])
        assert flt.x[0] == pytest.approx(0.5, rel=1e-14)
        assert flt.P[0, 0] == pytest.approx(0.5, rel=1e-14)


# --- the particle filter's BLAS threads ----------------------------------------------------

def test_particle_filter_limits_blas_threads_during_its_steps():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    seen = []

    def f(X, u):
        seen.append(max((i["num_threads"] for i in threadpoolctl.threadpool_info()
                         if i["user_api"] == "blas"), default=1))
        return X

    args = (f, lambda X: X, np.eye(2), np.eye(2), np.zeros(2), np.eye(2))
    limited = ParticleFilter(*args, n_particles=300, seed=4, blas_threads=1)
    free = ParticleFilter(*args, n_particles=300, seed=4)
    for flt in (limited, free):
        flt.predict()
        flt.update([0.1, -0.2])
    assert seen[0] == 1                                       # inside the limited filter's step
    np.testing.assert_allclose(limited.x, free.x, rtol=1e-13)  # same draws, same arithmetic
    with pytest.raises(ParameterError, match="blas_threads"):
        ParticleFilter(*args, blas_threads=0)


def test_optimal_proposal_particle_filter_accepts_singular_q():
    """Sigma = Q - K H Q is singular with Q (here exactly: noise on the velocities only,
    positions measured, so Sigma = Q and Cholesky fails): drawn from its PSD root.
    With many particles the posterior mean approaches the exact Kalman filter's."""
    Qv = np.diag([0.0, 0.02, 0.0, 0.02])
    R = 0.09 * np.eye(2)
    P0 = np.diag([1.0, 0.5, 1.0, 0.5])
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(Qv)
    pf = ParticleFilter(f_cv, h_cv, Qv, R, np.zeros(4), P0, n_particles=4000, seed=2, proposal="optimal", H=H_CV)
    zs = _zs(5)
    x, P = np.zeros(4), P0
    for z in zs:
        pf.predict()
        pf.update(z)
        x, P = F_CV @ x, F_CV @ P @ F_CV.T + Qv
        S = H_CV @ P @ H_CV.T + R
        K = np.linalg.solve(S, H_CV @ P).T
        x, P = x + K @ (z - H_CV @ x), P - K @ S @ K.T
    # Monte Carlo error of a weighted mean: a few sqrt(diag(P) / ESS)
    assert np.all(np.abs(pf.x - x) < 5 * np.sqrt(np.diag(P) / max(pf.ess, 1.0)))
