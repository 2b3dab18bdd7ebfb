"""The filterpy-shaped surface (issue 25): settable x and P, scalar R and z,
update(z, R=, hx_args=), predict(dt=, fx=), the read-outs y, S, SI,
log_likelihood, likelihood, mahalanobis, the hooks and vectorize=False.

Oracle: filterpy's UnscentedKalmanFilter (it computes with per-sigma-point
loops, inv() and scipy's logpdf), to 1e-8 relative; between our filters, the
UKF (full covariance) is the SRUKF's and EKF's oracle on linear models.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from t2biped.errors import ParameterError, ShapeError
from t2biped.estimation import EKF, SRUKF, UKF, ParticleFilter

DT = 0.5
F = np.array([[1.0, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1]])
Q = np.kron(np.eye(2), Q_discrete_white_noise(2, dt=DT, var=0.01))        # singular
R_RB = np.diag([0.5**2, 0.02**2])


def fx(x, dt):                           # filterpy's per-state functions, unchanged
    Fd = np.array([[1.0, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]])
    return Fd @ x


def hx(x):
    return np.array([math.hypot(x[0], x[2]), math.atan2(x[2], x[0])])


def f_batch(X, dt):
    return X @ np.array([[1.0, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]]).T


def h_batch(X):
    return np.column_stack([np.hypot(X[:, 0], X[:, 2]), np.arctan2(X[:, 2], X[:, 0])])


def _track(n=25, seed=4):
    rng = np.random.default_rng(seed)
    x, zs = np.array([10.0, 1.0, 5.0, 0.5]), []
    for _ in range(n):
        x = F @ x
        zs.append(hx(x) + rng.standard_normal(2) * np.sqrt(np.diag(R_RB)))
    return zs


X0, P0 = np.array([9.0, 0.8, 5.5, 0.4]), np.diag([4.0, 1.0, 4.0, 1.0])
ALPHA, BETA, KAPPA = 0.3, 2.0, 0.0


def _filterpy():
    pts = MerweScaledSigmaPoints(4, alpha=ALPHA, beta=BETA, kappa=KAPPA)
    fp = UnscentedKalmanFilter(4, 2, DT, hx, fx, pts)
    fp.x, fp.P, fp.Q, fp.R = X0.copy(), P0.copy(), Q.copy(), R_RB.copy()
    return fp


def _ours(cls, **kw):
    ut = {} if cls is EKF else dict(alpha=ALPHA, beta=BETA, kappa=KAPPA)
    return cls(f_batch, h_batch, Q, R_RB, X0, P0, dt=DT, **ut, **kw)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("cls", [UKF, SRUKF])
@pytest.mark.parametrize("vectorize", [True, False])
def test_readouts_match_filterpy(cls, vectorize):
    fp = _filterpy()
    flt = _ours(cls) if vectorize else cls(fx, hx, Q, R_RB, X0, P0, alpha=ALPHA, beta=BETA, kappa=KAPPA,
                                           dt=DT, vectorize=False)
    worst = {}
    for z in _track():
        fp.predict()
        flt.predict()
        fp.update(z)
        flt.update(z)
        for name in ("x", "P", "y", "S", "SI", "K"):
            worst[name] = max(worst.get(name, 0.0), _rel(getattr(flt, name), getattr(fp, name)))
        for name in ("log_likelihood", "likelihood", "mahalanobis"):
            worst[name] = max(worst.get(name, 0.0), abs(getattr(flt, name) / getattr(fp, name) - 1))
    assert max(worst.values()) < 1e-8, worst


def test_readouts_before_any_update_are_filterpys():
    fp, flt = _filterpy(), _ours(SRUKF)
    assert np.array_equal(flt.y, np.zeros(2)) and np.array_equal(flt.S, np.zeros((2, 2)))
    assert flt.log_likelihood == fp.log_likelihood and flt.likelihood == fp.likelihood
    assert flt.mahalanobis == 0.0


def test_readouts_are_consistent_with_each_other():
    flt = _ours(EKF)
    flt.predict()
    flt.update(_track(1)[0])
    S, y = flt.S, flt.y
    np.testing.assert_allclose(flt.SI @ S, np.eye(2), atol=1e-12 * np.linalg.cond(S))
    assert flt.mahalanobis == pytest.approx(math.sqrt(y @ np.linalg.solve(S, y)), rel=1e-12)
    expect = -0.5 * (2 * math.log(2 * math.pi) + math.log(np.linalg.det(S)) + flt.mahalanobis**2)
    assert flt.log_likelihood == pytest.approx(expect, rel=1e-12)
    with pytest.raises(ValueError, match="read-only"):
        flt.S[0, 0] = 1.0


def test_dt_and_fx_per_call_match_filterpy():
    fp, flt = _filterpy(), _ours(UKF)
    for k, z in enumerate(_track(10)):
        dt = 0.1 * (k + 1)
        fp.predict(dt=dt)
        flt.predict(dt=dt)
        fp.update(z)
        flt.update(z)
    assert _rel(flt.x, fp.x) < 1e-8 and _rel(flt.P, fp.P) < 1e-8
    # fx for one call
    still = lambda X, dt: X                                               # noqa: E731
    before = np.array(flt.x)
    flt.predict(fx=still)
    np.testing.assert_array_equal(flt.x, before)
    # the native convention refuses a dt it cannot pass
    native = UKF(lambda X, u: X, h_batch, Q, R_RB, X0, P0)
    with pytest.raises(ParameterError, match="construct the filter with dt"):
        native.predict(dt=0.1)
    with pytest.raises(ParameterError, match="keyword"):
        flt.predict(np.zeros(4))


@pytest.mark.parametrize("cls", [UKF, SRUKF, EKF])
def test_update_with_R_override_equals_a_filter_with_that_R(cls):
    R2 = np.diag([2.0, 0.05**2])
    a, b = _ours(cls), cls(f_batch, h_batch, Q, R2, X0, P0, dt=DT,
                           **({} if cls is EKF else dict(alpha=ALPHA, beta=BETA, kappa=KAPPA)))
    for z in _track(5):
        a.predict()
        b.predict()
        a.update(z, R=R2)
        b.update(z)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-13)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=1e-14 * np.abs(b.P).max())
    assert np.array_equal(a.R, R_RB)                                      # the filter's own R untouched


@pytest.mark.parametrize("cls", [UKF, SRUKF, EKF])
def test_hx_args_and_kwargs(cls):
    def h_off(X, offset, *, scale=1.0):
        return scale * h_batch(X) + offset
    flt, ref = _ours(cls), _ours(cls)
    z = _track(1)[0]
    flt.predict()
    ref.predict()
    flt.update(z + 1.0, hx_args=(1.0,), hx=h_off)
    ref.update(z)
    # EKF: central differences of h + 1 carry rounding eps^(2/3) |h| / |dh| (~1e-10), not the offset
    np.testing.assert_allclose(flt.x, ref.x, rtol=1e-9 if cls is EKF else 1e-12)
    flt.update(z + 1.0, hx_args=1.0, hx=h_off, scale=1.0)              # a lone argument, filterpy's EKF style
    assert np.isfinite(flt.x).all()


@pytest.mark.parametrize("cls", [UKF, SRUKF, EKF])
def test_scalar_R_and_scalar_z_for_a_1d_measurement(cls):
    h1 = lambda X: X[:, :1]                                               # noqa: E731
    mk = lambda R: cls(lambda X, u: X, h1, 0.01 * np.eye(2), R, np.zeros(2), np.eye(2))  # noqa: E731
    a, b = mk(0.5), mk([[0.5]])
    for flt, z in ((a, 0.3), (b, [0.3])):
        flt.predict()
        flt.update(z)
    np.testing.assert_array_equal(a.x, b.x)
    a.R = 2.0
    assert np.array_equal(a.R, [[2.0]])
    with pytest.raises(ShapeError):
        a.update([0.1, 0.2])


@pytest.mark.parametrize("cls", [UKF, SRUKF, EKF])
def test_settable_x_and_P(cls):
    flt, ref = _ours(cls), _ours(UKF)
    for g in (flt, ref):
        g.x = [9.5, 1.0, 5.0, 0.5]
        g.P = P0 * 3.0
    assert np.array_equal(flt.x, [9.5, 1.0, 5.0, 0.5])
    np.testing.assert_allclose(flt.P, 3.0 * P0, rtol=1e-15)
    if cls is SRUKF:
        np.testing.assert_allclose(flt.sqrtP, np.linalg.cholesky(3.0 * P0), rtol=1e-15)
    for g in (flt, ref):
        g.predict()
        g.update(_track(1)[0])
    if cls is not EKF:
        np.testing.assert_allclose(flt.x, ref.x, rtol=1e-12)
        np.testing.assert_allclose(flt.P, ref.P, rtol=1e-11, atol=1e-13 * np.abs(ref.P).max())
    with pytest.raises(ValueError, match="read-only"):
        flt.P *= 100.0
    flt.P = flt.P * 100.0                                                  # the way to scale it
    with pytest.raises(ValueError, match="read-only"):
        flt.x[0] = 1.0
    with pytest.raises(ShapeError):
        flt.x = np.zeros(3)
    with pytest.raises(ParameterError, match="P is not positive semi-definite"):
        flt.P = -np.eye(4)
    flt.P = np.diag([1.0, 0.0, 1.0, 0.0])                                # PSD accepted
    flt.predict()
    assert np.isfinite(flt.P).all()


def test_particle_filter_refuses_setting_its_moments():
    pf = ParticleFilter(lambda X, u: X, lambda X: X, np.eye(2), np.eye(2), np.zeros(2), np.eye(2),
                        n_particles=20, seed=0)
    with pytest.raises(ParameterError, match="particles"):
        pf.x = np.ones(2)
    with pytest.raises(ParameterError, match="particles"):
        pf.P = np.eye(2)


def test_srukf_root_renamed_and_old_names_deprecated():
    flt = _ours(SRUKF)
    np.testing.assert_allclose(flt.sqrtP @ flt.sqrtP.T, flt.P, rtol=1e-14)
    with pytest.warns(DeprecationWarning, match="sqrtP_prior"):
        np.testing.assert_array_equal(flt.S_prior, flt.sqrtP_prior)
    with pytest.warns(DeprecationWarning, match="sqrtP_post"):
        np.testing.assert_array_equal(flt.S_post, flt.sqrtP_post)


# --- hooks ----------------------------------------------------------------------------------

def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def residual_h_1(a, b):                   # filterpy-style, per state
    y = a - b
    y[1] = _wrap(y[1])
    return y


def residual_h(A, b):                     # the same, batched
    Y = A - b
    Y[:, 1] = _wrap(Y[:, 1])
    return Y


def z_mean_1(sigmas, Wm):                 # filterpy's circular mean for the bearing
    z = np.zeros(2)
    z[0] = Wm @ sigmas[:, 0]
    z[1] = math.atan2(Wm @ np.sin(sigmas[:, 1]), Wm @ np.cos(sigmas[:, 1]))
    return z


@pytest.mark.parametrize("cls", [UKF, SRUKF])
@pytest.mark.parametrize("vectorize", [True, False])
def test_residual_and_mean_hooks_match_filterpy(cls, vectorize):
    """Bearing near +-pi (target behind the sensor): hooks by filterpy's names."""
    pts = MerweScaledSigmaPoints(4, alpha=ALPHA, beta=BETA, kappa=KAPPA)
    fp = UnscentedKalmanFilter(4, 2, DT, hx, fx, pts, residual_z=residual_h_1, z_mean_fn=z_mean_1,
                               state_add=np.add, residual_x=np.subtract)
    x0 = np.array([-10.0, 0.5, 0.1, -0.3])
    fp.x, fp.P, fp.Q, fp.R = x0.copy(), P0 * 0.1, Q.copy(), R_RB.copy()
    hooks = dict(residual_z=residual_h if vectorize else residual_h_1, z_mean_fn=z_mean_1,
                 state_add=np.add, residual_x=np.subtract)
    flt = cls(f_batch if vectorize else fx, h_batch if vectorize else hx, Q, R_RB, x0, P0 * 0.1,
              alpha=ALPHA, beta=BETA, kappa=KAPPA, dt=DT, vectorize=vectorize, **hooks)
    rng = np.random.default_rng(1)
    xt = x0.copy()
    worst = 0.0
    for _ in range(20):
        xt = F @ xt
        z = hx(xt) + rng.standard_normal(2) * np.sqrt(np.diag(R_RB))
        z[1] = _wrap(z[1])
        fp.predict()
        flt.predict()
        fp.update(z)
        flt.update(z)
        worst = max(worst, _rel(flt.x, fp.x), _rel(flt.P, fp.P), _rel(flt.y, fp.y), _rel(flt.S, fp.S))
    assert worst < 1e-8, worst
    assert np.abs(flt.x[[0, 2]] - xt[[0, 2]]).max() < 1.0                  # it tracks across +-pi


def test_srukf_equals_ukf_with_a_residual_x_hook():
    """An angle state wrapped by residual_x: the SRUKF's QR of the wrapped
    residuals gives the UKF's covariance of them."""
    def f_turn(X, u):
        Y = X.copy()
        Y[:, 0] = X[:, 0] + 0.3 * X[:, 1]
        return Y

    def res_x(A, b):
        D = A - b
        D[:, 0] = _wrap(D[:, 0])
        return D

    def h_turn(X):
        return np.column_stack([np.cos(X[:, 0]), np.sin(X[:, 0])])

    args = (f_turn, h_turn, np.diag([1e-3, 1e-4]), 0.01 * np.eye(2), np.array([3.0, 0.5]), np.diag([0.05, 0.01]))
    sr, uk = SRUKF(*args, residual_x=res_x), UKF(*args, residual_x=res_x)
    for k in range(15):
        t = 3.0 + 0.5 * 0.3 * (k + 1)
        for flt in (sr, uk):
            flt.predict()
            flt.update([math.cos(t), math.sin(t)])
    np.testing.assert_allclose(sr.x, uk.x, rtol=1e-12)
    np.testing.assert_allclose(sr.P, uk.P, rtol=1e-10, atol=1e-13 * np.abs(uk.P).max())


def test_bad_hooks_are_named():
    with pytest.raises(ParameterError, match="residual_z must be callable"):
        _ours(UKF, residual_z=3)
    flt = _ours(SRUKF, residual_z=lambda A, b: (A - b)[:, :1])
    flt.predict()
    with pytest.raises(ValueError, match="residual function returned shape"):
        flt.update(_track(1)[0])
