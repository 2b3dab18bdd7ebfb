"""SRUKF / UKF / EKF / particle filter against independent oracles.

Oracles: the exact Kalman filter (written out below, independent of the
package), the full-covariance UKF for the square-root UKF, chi-square
bounds for the NEES, and the Kalman answer for the particle filter.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from t2biped.errors import ParameterError, ShapeError
from t2biped.estimation import EKF, SRUKF, UKF, ParticleFilter, merwe_weights, systematic_resample

# --- models -------------------------------------------------------------------

DT = 0.05


def f_nl(X: np.ndarray, u: object) -> np.ndarray:
    """Two coupled damped nonlinear oscillators, state [a, da, b, db]."""
    a, da, b, db = X.T
    return np.column_stack([
        a + DT * da,
        da - DT * (np.sin(a) + 0.1 * da + 0.3 * b * db),
        b + DT * db,
        db - DT * (b + 0.2 * np.cos(a) * db),
    ])


def h_nl(X: np.ndarray) -> np.ndarray:
    """Partial (2 of 4), nonlinear, two-dimensional measurement."""
    return np.column_stack([np.sin(X[:, 0]) + X[:, 2], X[:, 1] * X[:, 3] + 0.1 * X[:, 0] ** 2])


Q_NL = 1e-3 * np.eye(4) + 1e-4
R_NL = np.diag([1e-2, 2e-2])
X0_NL = np.array([0.5, 0.0, 0.3, 0.1])
P0_NL = 0.05 * np.eye(4) + 0.01


def simulate(f, h, Q, R, x0, steps, rng, u_seq=None):
    n, m = len(x0), R.shape[0]
    xt, xs, ys = np.array(x0, float), [], []
    for k in range(steps):
        u = None if u_seq is None else u_seq[k]
        xt = f(xt[None], u)[0] + rng.multivariate_normal(np.zeros(n), Q)
        ys.append(h(xt[None])[0] + rng.multivariate_normal(np.zeros(m), R))
        xs.append(xt)
    return np.array(xs), np.array(ys)


def run_filter(flt, ys, u_seq=None):
    out = []
    for k, y in enumerate(ys):
        flt.predict(None if u_seq is None else u_seq[k])
        out.append((flt.x_prior.copy(), flt.P_prior.copy()))
        flt.update(y)
        out.append((flt.x.copy(), flt.P.copy()))
    return out


def max_rel_diff(a, b):
    dx = max(np.abs(xa - xb).max() / max(1.0, np.abs(xb).max()) for (xa, _), (xb, _) in zip(a, b))
    dP = max(np.abs(Pa - Pb).max() / np.abs(Pb).max() for (_, Pa), (_, Pb) in zip(a, b))
    return dx, dP


# --- SRUKF == UKF ---------------------------------------------------------------------

@pytest.mark.parametrize("w0_in_qr", [True, False])
def test_srukf_equals_ukf_positive_w0(w0_in_qr: bool) -> None:
    """alpha = 1, beta = 2, kappa = 0 (the paper): W0c = 2 > 0."""
    _, ys = simulate(f_nl, h_nl, Q_NL, R_NL, X0_NL, 80, np.random.default_rng(1))
    sr = SRUKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL, w0_in_qr=w0_in_qr)
    uk = UKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL)
    assert sr.weights.Wc0 == pytest.approx(2.0)
    a, b = run_filter(sr, ys), run_filter(uk, ys)
    dx, dP = max_rel_diff(a, b)
    assert dx < 1e-12 and dP < 1e-12, (dx, dP)
    assert sr.n_recoveries == 0 and uk.n_recoveries == 0
    # S is the Cholesky factor of P (lower, non-negative diagonal)
    np.testing.assert_allclose(sr.sqrtP, np.linalg.cholesky(uk.P), atol=1e-12)


def test_srukf_equals_ukf_negative_w0() -> None:
    """alpha = 1e-3: W0c ~ -1e6, so every step needs the cholupdate *downdate*.

    With weights ~ +-1/alpha^2 the unscented mean is a second difference of f
    over sigma points only ~gamma*sigma ~ 1e-4 apart, so one rounding of f
    (~1e-16 |f|) moves it by ~1e-11: the UKF itself is only reproducible to
    that level. We measure that floor (the UKF against itself with x0 moved by
    a few ulps) and require the SRUKF to agree with the UKF to within it, and
    to about 1e-10 in absolute terms.
    """
    _, ys = simulate(f_nl, h_nl, Q_NL, R_NL, X0_NL, 80, np.random.default_rng(2))
    kw = dict(alpha=1e-3, beta=2.0, kappa=0.0)
    sr = SRUKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL, **kw)
    assert sr.weights.Wc0 < -1e5
    uk = UKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL, **kw)
    uk2 = UKF(f_nl, h_nl, Q_NL, R_NL, X0_NL * (1 + 4e-16), P0_NL, **kw)
    a, b, c = run_filter(sr, ys), run_filter(uk, ys), run_filter(uk2, ys)
    dx, dP = max_rel_diff(a, b)
    floor_x, floor_P = max_rel_diff(c, b)
    assert floor_x > 0  # the perturbation does reach the result
    # An absolute cap from the weights, not from one machine's digits: one weighted sum
    # rounds by up to eps * sum|W| (sum|W| ~ 2 / alpha^2 = 2e6, so ~4e-10 relative), and
    # 80 steps may accumulate that linearly. (1.1e-9 is seen on OpenBLAS 0.3.31.)
    cap = np.finfo(float).eps * (np.abs(sr.weights.Wm).sum() + np.abs(sr.weights.Wc).sum()) * len(ys)
    assert dx < max(10 * floor_x, 1e-12) and dx < cap, (dx, floor_x, cap)
    assert dP < max(10 * floor_P, 1e-12) and dP < cap, (dP, floor_P, cap)
    assert sr.n_recoveries == 0 and uk.n_recoveries == 0


def test_srukf_reads_out_prior_for_next_sample() -> None:
    """x_prior after predict(u_k) is the a priori x(k+1|k); x_post is kept."""
    sr = SRUKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL)
    sr.update(h_nl(X0_NL[None])[0])
    x_post = sr.x.copy()
    sr.predict()
    np.testing.assert_array_equal(sr.x_post, x_post)
    np.testing.assert_array_equal(sr.x, sr.x_prior)
    np.testing.assert_allclose(sr.P_prior, sr.sqrtP_prior @ sr.sqrtP_prior.T)
    assert sr.K is not None and sr.K.shape == (4, 2)


# --- linear-Gaussian: all Kalman filters are the exact KF ----------------------------------

def exact_kf(F, B, H, Q, R, x0, P0, ys, us):
    x, P, out = x0.copy(), P0.copy(), []
    for y, u in zip(ys, us):
        x = F @ x + B @ u
        P = F @ P @ F.T + Q
        out.append((x.copy(), P.copy()))
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        x = x + K @ (y - H @ x)
        P = P - K @ S @ K.T
        out.append((x.copy(), P.copy()))
    return out


def _linear_problem(n=6, m=3, steps=60, seed=4):
    rng = np.random.default_rng(seed)
    Qr, _ = np.linalg.qr(rng.standard_normal((n, n)))
    F = Qr * 0.98
    B = rng.standard_normal((n, 2))
    H = rng.standard_normal((m, n))
    A = rng.standard_normal((n, n))
    Q = 0.01 * (A @ A.T / n + np.eye(n))
    R = 0.1 * np.eye(m) + 0.02
    x0, P0 = rng.standard_normal(n), np.eye(n)
    us = rng.standard_normal((steps, 2))
    f = lambda X, u: X @ F.T + B @ u  # noqa: E731
    h = lambda X: X @ H.T  # noqa: E731
    _, ys = simulate(f, h, Q, R, x0, steps, rng, us)
    return F, B, H, Q, R, x0, P0, ys, us, f, h


@pytest.mark.parametrize("make, tol", [
    (lambda f, h, Q, R, x0, P0, F, H: UKF(f, h, Q, R, x0, P0), 1e-11),
    (lambda f, h, Q, R, x0, P0, F, H: UKF(f, h, Q, R, x0, P0, alpha=0.5, beta=2.0, kappa=1.0), 1e-11),
    (lambda f, h, Q, R, x0, P0, F, H: SRUKF(f, h, Q, R, x0, P0), 1e-11),
    (lambda f, h, Q, R, x0, P0, F, H: SRUKF(f, h, Q, R, x0, P0, w0_in_qr=False), 1e-11),
    # alpha = 1e-3: the unscented mean carries ~1e-10 of rounding (see the negative-W0 test)
    (lambda f, h, Q, R, x0, P0, F, H: SRUKF(f, h, Q, R, x0, P0, alpha=1e-3), 2e-9),
    (lambda f, h, Q, R, x0, P0, F, H: UKF(f, h, Q, R, x0, P0, alpha=1e-3), 2e-9),
    (lambda f, h, Q, R, x0, P0, F, H: SRUKF(f, h, Q, R, x0, P0, alpha=0.5, beta=2.0, kappa=1.0), 1e-11),
    (lambda f, h, Q, R, x0, P0, F, H: SRUKF(f, h, Q, R, x0, P0, alpha=0.5, beta=0.0, kappa=1.0), 1e-11),
    (lambda f, h, Q, R, x0, P0, F, H: SRUKF(f, h, Q, R, x0, S0=np.linalg.cholesky(P0)), 1e-11),
    (lambda f, h, Q, R, x0, P0, F, H: EKF(f, h, Q, R, x0, P0, F_jac=lambda x, u: F, H_jac=lambda x: H), 1e-11),
], ids=["UKF", "UKF-a.5k1", "SRUKF", "SRUKF-literal", "SRUKF-a1e-3", "UKF-a1e-3", "SRUKF-a.5k1",
        "SRUKF-a.5b0k1-W0c<0", "SRUKF-S0", "EKF-jac"])
def test_kalman_filters_equal_exact_kf_on_linear_model(make, tol: float) -> None:
    F, B, H, Q, R, x0, P0, ys, us, f, h = _linear_problem()
    ref = exact_kf(F, B, H, Q, R, x0, P0, ys, us)
    got = run_filter(make(f, h, Q, R, x0, P0, F, H), ys, us)
    dx, dP = max_rel_diff(got, ref)
    assert dx < tol and dP < tol, (dx, dP)


def test_ekf_finite_difference_jacobians_on_linear_model() -> None:
    F, B, H, Q, R, x0, P0, ys, us, f, h = _linear_problem()
    ref = exact_kf(F, B, H, Q, R, x0, P0, ys, us)
    dx, dP = max_rel_diff(run_filter(EKF(f, h, Q, R, x0, P0), ys, us), ref)
    assert dx < 1e-8 and dP < 1e-8, (dx, dP)  # central differences of a linear map: rounding only


# --- consistency: NEES inside chi-square bounds ----------------------------------------------

PEND_DT, PEND_G = 0.05, 9.81


def f_pend(X: np.ndarray, u: object) -> np.ndarray:
    """Damped pendulum [theta, omega], one RK4 step of PEND_DT (batched)."""
    def d(Z):
        return np.column_stack([Z[:, 1], -PEND_G * np.sin(Z[:, 0]) - 0.1 * Z[:, 1]])
    k1 = d(X)
    k2 = d(X + PEND_DT / 2 * k1)
    k3 = d(X + PEND_DT / 2 * k2)
    k4 = d(X + PEND_DT * k3)
    return X + PEND_DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def h_pend(X: np.ndarray) -> np.ndarray:
    return np.sin(X[:, :1])  # horizontal bob position (unit length): nonlinear, partial


Q_P, R_P = np.diag([1e-5, 4e-4]), np.array([[0.05**2]])
X0_P, P0_P = np.array([1.0, 0.0]), np.diag([0.3**2, 0.5**2])


def nees_runs(make, runs: int, steps: int) -> np.ndarray:
    """NEES e^T P^-1 e of the posterior, (runs, steps); truth x(0) ~ N(x0, P0)."""
    out = np.empty((runs, steps))
    for r in range(runs):
        rng = np.random.default_rng(1000 + r)
        x0_true = X0_P + rng.standard_normal(2) * np.sqrt(np.diag(P0_P))
        xs, ys = simulate(f_pend, h_pend, Q_P, R_P, x0_true, steps, rng)
        flt = make()
        for k in range(steps):
            flt.predict()
            flt.update(ys[k])
            e = xs[k] - flt.x
            out[r, k] = e @ np.linalg.solve(flt.P, e)
    return out


RUNS, STEPS = 50, 60
LO, HI = chi2.ppf([0.025, 0.975], RUNS * 2) / RUNS          # per-step average NEES, 95 %
LO_ALL, HI_ALL = chi2.ppf([0.0005, 0.9995], RUNS * STEPS * 2) / (RUNS * STEPS)


@pytest.mark.parametrize("name", ["SRUKF", "UKF"])
def test_nees_within_chi2_bounds_on_pendulum(name: str) -> None:
    """(The EKF is overconfident on this benchmark -- about 63 % of the steps
    inside the 95 % bounds, mean NEES ~2.4 -- so it is not asserted here.)"""
    cls = {"SRUKF": SRUKF, "UKF": UKF}[name]
    E = nees_runs(lambda: cls(f_pend, h_pend, Q_P, R_P, X0_P, P0_P), RUNS, STEPS)
    per_step = E.mean(axis=0)
    inside = np.mean((per_step > LO) & (per_step < HI))
    # 95 % bounds: a consistent filter has ~95 % of the steps inside.
    assert inside >= 0.85, (name, inside, per_step.min(), per_step.max())
    # Overall time average: chi2 with RUNS*STEPS*2 dof; loose (the filters are approximations).
    assert 0.9 * LO_ALL < E.mean() < 1.15 * HI_ALL, (name, E.mean(), LO_ALL, HI_ALL)


def test_nees_test_detects_an_overconfident_filter() -> None:
    """The same test rejects an SRUKF told Q/10: the bounds have power."""
    E = nees_runs(lambda: SRUKF(f_pend, h_pend, Q_P / 10, R_P, X0_P, P0_P), RUNS, STEPS)
    per_step = E.mean(axis=0)
    assert np.mean((per_step > LO) & (per_step < HI)) < 0.5
    assert E.mean() > 1.15 * HI_ALL


# --- particle filter ---------------------------------------------------------------------------

def _cv_model():
    dt = 0.1
    F = np.array([[1.0, dt], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = 0.5 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    R = np.array([[0.2]])
    return F, H, Q, R, np.array([0.0, 1.0]), np.eye(2)


def test_particle_filter_mean_approaches_kalman() -> None:
    F, H, Q, R, x0, P0 = _cv_model()
    f = lambda X, u: X @ F.T  # noqa: E731
    h = lambda X: X @ H.T  # noqa: E731
    _, ys = simulate(f, h, Q, R, x0, 30, np.random.default_rng(5))
    ref = exact_kf(F, np.zeros((2, 1)), H, Q, R, x0, P0, ys, np.zeros((30, 1)))[1::2]
    rms = []
    for N in (100, 1000, 10000):
        err = []
        for seed in range(4):
            pf = ParticleFilter(f, h, Q, R, x0, P0, n_particles=N, seed=seed)
            for y, (xk, Pk) in zip(ys, ref):
                pf.predict()
                pf.update(y)
                err.append((pf.x - xk) / np.sqrt(np.diag(Pk)))
        rms.append(float(np.sqrt(np.mean(np.square(err)))))
    # Monte Carlo error ~ 1/sqrt(N): a factor ~10 from N = 100 to 10000.
    assert rms[0] > rms[1] > rms[2], rms
    assert rms[0] / rms[2] > 5 and rms[2] < 0.05, rms


def test_particle_filter_is_seeded_and_resamples() -> None:
    F, H, Q, R, x0, P0 = _cv_model()
    f = lambda X, u: X @ F.T  # noqa: E731
    h = lambda X: X @ H.T  # noqa: E731
    _, ys = simulate(f, h, Q, R, x0, 20, np.random.default_rng(6))

    def run(seed):
        pf = ParticleFilter(f, h, Q, R, x0, P0, seed=seed)
        return pf, run_filter(pf, ys)

    pf_a, a = run(3)
    _, b = run(3)
    _, c = run(np.random.default_rng(3))
    _, d = run(4)
    assert pf_a.n_particles == 200 and pf_a.particles.shape == (200, 2)
    assert all(np.array_equal(p[0], q[0]) for p, q in zip(a, b))
    assert all(np.array_equal(p[0], q[0]) for p, q in zip(a, c))
    assert not np.array_equal(a[-1][0], d[-1][0])
    assert pf_a.n_resamples > 0 and 1.0 <= pf_a.ess <= 200.0
    np.testing.assert_allclose(pf_a.weights.sum(), 1.0)


def test_systematic_resample_counts() -> None:
    """Each particle is copied floor(N w) or floor(N w) + 1 times."""
    rng = np.random.default_rng(0)
    w = rng.random(50) ** 3
    w /= w.sum()
    idx = systematic_resample(w, rng)
    counts = np.bincount(idx, minlength=50)
    assert counts.sum() == 50
    assert np.all(counts >= np.floor(50 * w)) and np.all(counts <= np.floor(50 * w) + 1)


# --- bad input -------------------------------------------------------------------------------------

ALL = [SRUKF, UKF, EKF, ParticleFilter]


def _make(cls, **kw):
    args = dict(f=f_nl, h=h_nl, Q=Q_NL, R=R_NL, x0=X0_NL, P0=P0_NL)
    args.update(kw)
    return cls(**args)


def _state(flt):
    return (flt.x.copy(), flt.P.copy(), flt.x_prior.copy(), flt.P_prior.copy(), flt.n_predicts, flt.n_updates)


def _same(a, b):
    return all(np.array_equal(p, q) for p, q in zip(a, b))


@pytest.mark.parametrize("cls", ALL)
def test_nonfinite_measurement_raises_and_leaves_state(cls) -> None:
    flt = _make(cls)
    flt.predict()
    before = _state(flt)
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(ValueError, match="NaN or inf"):
            flt.update(bad)
    with pytest.raises(ShapeError):
        flt.update([0.0, 0.0, 0.0])
    with pytest.raises(ShapeError):
        flt.update(np.zeros((2, 1)))
    with pytest.raises(ValueError):
        flt.update(["a", "b"])
    assert _same(before, _state(flt))


@pytest.mark.parametrize("cls", ALL)
def test_nonfinite_measurement_skip_policy(cls) -> None:
    flt = _make(cls, nonfinite_measurement="skip")
    flt.predict()
    flt.update([np.nan, 1.0])
    flt.update(None)
    assert flt.n_skipped_updates == 2 and flt.n_updates == 0
    np.testing.assert_array_equal(flt.x_post, flt.x_prior)
    np.testing.assert_array_equal(flt.P, flt.P_prior)
    with pytest.raises(ParameterError):
        _make(cls, nonfinite_measurement="ignore")


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("cls", ALL)
def test_model_returning_nan_or_wrong_shape_leaves_state(cls) -> None:
    flt = _make(cls)
    flt.predict()
    flt.update([0.3, 0.0])
    before = _state(flt)
    flt.f = lambda X, u: np.where(np.arange(len(X))[:, None] == 1, np.nan, X)  # one bad row
    with pytest.raises(ValueError, match=r"f\(X, u\) returned NaN"):
        flt.predict()
    flt.f = lambda X, u: X[:, :3]
    with pytest.raises(ShapeError):
        flt.predict()
    flt.f = f_nl
    flt.h = lambda X: np.full((X.shape[0], 2), np.inf)
    with pytest.raises(ValueError, match=r"h\(X\) returned NaN"):
        flt.update([0.0, 0.0])
    flt.h = lambda X: X
    with pytest.raises(ShapeError):
        flt.update([0.0, 0.0])
    assert _same(before, _state(flt))


@pytest.mark.parametrize("cls", ALL)
def test_bad_construction(cls) -> None:
    notpd = np.diag([1.0, 1.0, -1e-3, 1.0])
    with pytest.raises(ParameterError, match=r"Q is not positive semi-definite \(smallest eigenvalue -0.001"):
        _make(cls, Q=notpd)
    with pytest.raises(ParameterError, match="R is not positive definite"):
        _make(cls, R=np.diag([1.0, 0.0]))
    with pytest.raises(ParameterError, match="P0 is not positive semi-definite"):
        _make(cls, P0=notpd)
    with pytest.raises(ParameterError, match="not symmetric"):
        _make(cls, Q=Q_NL + np.triu(np.full((4, 4), 1e-3), 1))
    with pytest.raises(ParameterError, match="NaN"):
        _make(cls, R=np.array([[np.nan, 0], [0, 1.0]]))
    with pytest.raises(ShapeError):
        _make(cls, Q=np.eye(3))
    with pytest.raises(ShapeError):
        _make(cls, P0=np.eye(5))
    with pytest.raises(ShapeError):
        _make(cls, x0=np.zeros((4, 1)))
    with pytest.raises(ParameterError, match="exactly one"):
        _make(cls, S0=np.eye(4))
    with pytest.raises(ParameterError, match="exactly one"):
        _make(cls, P0=None)
    _make(cls, P0=None, S0=np.diag([1.0, 1.0, 0.0, 1.0]))   # a singular root: P0 PSD, accepted
    with pytest.raises(ParameterError, match="callable"):
        _make(cls, f="not a function")
    flt = _make(cls)
    with pytest.raises(ParameterError):
        flt.Q = -np.eye(4)
    with pytest.raises(ShapeError):
        flt.R = np.eye(3)


def test_bad_sigma_point_parameters() -> None:
    for kw in (dict(alpha=0.0), dict(alpha=-1.0), dict(kappa=-4.0), dict(beta=np.nan)):
        with pytest.raises(ParameterError):
            _make(SRUKF, **kw)
        with pytest.raises(ParameterError):
            _make(UKF, **kw)
    with pytest.raises(ParameterError):
        _make(ParticleFilter, n_particles=1)
    with pytest.raises(ParameterError):
        _make(ParticleFilter, resample_threshold=1.5)
    with pytest.raises(ParameterError):
        _make(EKF, fd_step=0.0)


def test_merwe_weights_values() -> None:
    w = merwe_weights(12, 1.0, 2.0, 0.0)  # the paper's choice
    assert w.lam == 0.0 and w.gamma == pytest.approx(np.sqrt(12))
    assert w.Wm[0] == 0.0 and w.Wc0 == 2.0 and w.Wi == pytest.approx(1 / 24)
    assert w.Wm.sum() == pytest.approx(1.0)
    w3 = merwe_weights(4, 1e-3, 2.0, 0.0)
    assert w3.Wm.sum() == pytest.approx(1.0) and w3.Wc0 == pytest.approx(1 - 1e6 + 3 - 1e-6)


def test_s0_any_square_root_and_readonly_outputs() -> None:
    rng = np.random.default_rng(9)
    A = rng.standard_normal((4, 4)) + 3 * np.eye(4)   # not triangular
    sr = _make(SRUKF, P0=None, S0=A)
    np.testing.assert_allclose(sr.P, A @ A.T, atol=1e-12)
    assert np.allclose(np.triu(sr.sqrtP, 1), 0) and np.all(np.diagonal(sr.sqrtP) > 0)
    uk = _make(UKF, P0=None, S0=A)
    np.testing.assert_allclose(uk.P, A @ A.T, atol=1e-12)
    sr.predict()
    with pytest.raises(ValueError):
        sr.x[0] = 1.0  # read-only: callers cannot corrupt the filter state


@pytest.mark.parametrize("cls", [SRUKF, UKF, EKF])
def test_noise_setters_take_effect(cls) -> None:
    """Changing Q and R on a running filter equals a filter built with them."""
    _, ys = simulate(f_nl, h_nl, Q_NL, R_NL, X0_NL, 10, np.random.default_rng(3))
    a, b = _make(cls), _make(cls, Q=2 * Q_NL, R=3 * R_NL)
    a.Q, a.R = 2 * Q_NL, 3 * R_NL
    ra, rb = run_filter(a, ys), run_filter(b, ys)
    assert max_rel_diff(ra, rb) == (0.0, 0.0)
    c = _make(cls)
    assert max_rel_diff(run_filter(c, ys), ra)[1] > 1e-3  # and it does change the answer
