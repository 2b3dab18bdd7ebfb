"""batch_filter and the unscented RTS smoothers (issue 25).

Oracles: the exact Kalman filter and RTS smoother on a linear model (written
here in numpy), filterpy's UnscentedKalmanFilter.batch_filter / rts_smoother
on a nonlinear one, and the plain (covariance) smoother for the square-root
one.
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from t2biped.errors import ShapeError
from t2biped.estimation import EKF, SRUKF, UKF

DT = 1.0
F = np.array([[1.0, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1]])
H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
Q = np.kron(np.eye(2), Q_discrete_white_noise(2, dt=DT, var=0.1))       # singular, as in filterpy's tests
R = np.diag([4.0, 9.0])
X0, P0 = np.array([0.0, 1.0, 0.0, 0.5]), np.diag([10.0, 2.0, 10.0, 2.0])


def f_lin(X, u):
    return X @ F.T


def h_lin(X):
    return X @ H.T


def _zs(N=40, missing=(7, 8, 21)):
    rng = np.random.default_rng(8)
    x, zs = X0.copy(), []
    for k in range(N):
        x = F @ x + np.array([0.0, 0.05, 0.0, -0.05]) * rng.standard_normal()
        zs.append(None if k in missing else H @ x + rng.standard_normal(2) * np.sqrt(np.diag(R)))
    return zs


def exact_kalman_rts(zs):
    """The linear Kalman filter and RTS smoother (Rauch, Tung, Striebel 1965)."""
    x, P = X0.copy(), P0.copy()
    xs, Ps, xp, Pp = [], [], [], []
    for z in zs:
        x, P = F @ x, F @ P @ F.T + Q
        xp.append(x)
        Pp.append(P)
        if z is not None:
            S = H @ P @ H.T + R
            K = np.linalg.solve(S, H @ P).T
            x, P = x + K @ (z - H @ x), P - K @ S @ K.T
        xs.append(x)
        Ps.append(P)
    xs_s, Ps_s = list(xs), list(Ps)
    for k in range(len(zs) - 2, -1, -1):
        G = Ps[k] @ F.T @ np.linalg.inv(Pp[k + 1])
        xs_s[k] = xs[k] + G @ (xs_s[k + 1] - xp[k + 1])
        Ps_s[k] = Ps[k] + G @ (Ps_s[k + 1] - Pp[k + 1]) @ G.T
    return np.array(xs), np.array(Ps), np.array(xs_s), np.array(Ps_s)


def _err(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("cls", [UKF, SRUKF, EKF])
def test_batch_filter_equals_the_exact_kalman_filter_with_missing_measurements(cls):
    zs = _zs()
    xs, Ps = cls(f_lin, h_lin, Q, R, X0, P0).batch_filter(zs)
    kx, kP, _, _ = exact_kalman_rts(zs)
    assert xs.shape == (40, 4) and Ps.shape == (40, 4, 4)
    # 40 steps of rounding in both (each ~eps cond(P)), different operation orders
    assert _err(xs, kx) < 1e-10 and _err(Ps, kP) < 1e-10, (_err(xs, kx), _err(Ps, kP))


@pytest.mark.parametrize("cls", [UKF, SRUKF])
@pytest.mark.parametrize("alpha", [1.0, 0.1])
def test_rts_smoother_equals_the_exact_rts_smoother(cls, alpha):
    zs = _zs()
    flt = cls(f_lin, h_lin, Q, R, X0, P0, alpha=alpha)
    xs, Ps = flt.batch_filter(zs)
    xs_s, Ps_s, Ks = flt.rts_smoother(xs, Ps)
    _, _, ex, eP = exact_kalman_rts(zs)
    assert _err(xs_s, ex) < 1e-10 and _err(Ps_s, eP) < 1e-10, (_err(xs_s, ex), _err(Ps_s, eP))
    assert np.array_equal(Ks[-1], np.zeros((4, 4)))
    assert np.trace(Ps_s[10]) < np.trace(Ps[10])                          # smoothing helps


def test_square_root_smoother_equals_the_plain_one():
    zs = _zs()
    uk = UKF(f_lin, h_lin, Q, R, X0, P0, alpha=0.5)
    sr = SRUKF(f_lin, h_lin, Q, R, X0, P0, alpha=0.5)
    xs, Ps = uk.batch_filter(zs)
    a = uk.rts_smoother(xs, Ps)
    b = sr.rts_smoother(xs, Ps)
    xs2, Ps2, roots = SRUKF(f_lin, h_lin, Q, R, X0, P0, alpha=0.5).batch_filter(zs, return_sqrt=True)
    c_x, c_S, _ = sr.rts_smoother_sqrt(xs2, roots)
    assert _err(b[0], a[0]) < 1e-10 and _err(b[1], a[1]) < 1e-10 and _err(b[2], a[2]) < 1e-10
    assert _err(c_x, a[0]) < 1e-10 and _err(c_S @ np.swapaxes(c_S, 1, 2), a[1]) < 1e-10
    assert np.allclose(c_S, np.tril(c_S)) and (np.diagonal(c_S, axis1=1, axis2=2) >= 0).all()


@pytest.mark.parametrize("alpha", [1.0, 1e-2])                           # W0c >= 0 folded; W0c < 0 downdated
def test_square_root_smoother_stays_positive_definite_when_ill_conditioned(alpha):
    """Two random walks whose sum is measured almost exactly: the sum is known
    to 1e-12, the difference to 1 (cond(P) ~ 1e12). The plain smoother forms
    P_k + G (Ps - P^-) G^T, a difference of nearly equal matrices; the
    square-root one never subtracts."""
    Qi = 1e-14 * np.eye(2)
    Ri = np.array([[1e-12]])
    f = lambda X, u: X                                                    # noqa: E731
    h = lambda X: X[:, :1] + X[:, 1:]                                     # noqa: E731
    rng = np.random.default_rng(3)
    zs = [np.array([1.0 + 1e-6 * rng.standard_normal()]) for _ in range(60)]
    x0, P0i = np.array([0.0, 0.1]), np.eye(2)
    uk, sr = UKF(f, h, Qi, Ri, x0, P0i, alpha=alpha), SRUKF(f, h, Qi, Ri, x0, P0i, alpha=alpha)
    xs, Ps, roots = sr.batch_filter(zs, return_sqrt=True)
    xs_s, S_s, _ = sr.rts_smoother_sqrt(xs, roots)
    Ps_s = S_s @ np.swapaxes(S_s, 1, 2)
    for P in Ps_s:                                                        # positive definite: Cholesky succeeds
        np.linalg.cholesky(P)
    assert (np.abs(np.diagonal(S_s, axis1=1, axis2=2)) > 0).all()
    conds = [np.linalg.cond(S) ** 2 for S in S_s]
    assert min(conds) > 1e10                                              # the case is ill-conditioned
    # Accuracy against the same smoother in extended precision (F = I: P^- = P_k + Q,
    # G = P_k (P^-)^-1) from the same filtered roots: rounding of the gain grows
    # like eps sqrt(cond(P)) (the roots' condition), far below eps cond(P) ~ 1e-4.
    L = np.longdouble
    R_, X_ = roots.astype(L), xs.astype(L)
    P_ = np.einsum("kij,klj->kil", R_, R_)
    xe, Qe = X_.copy(), Qi.astype(L)
    for k in range(len(zs) - 2, -1, -1):
        Pp = P_[k] + Qe
        det = Pp[0, 0] * Pp[1, 1] - Pp[0, 1] * Pp[1, 0]
        Pp_inv = np.array([[Pp[1, 1], -Pp[0, 1]], [-Pp[1, 0], Pp[0, 0]]], dtype=L) / det
        xe[k] = X_[k] + P_[k] @ Pp_inv @ (xe[k + 1] - X_[k])
    tol = 100 * np.finfo(float).eps * np.sqrt(max(conds)) * float(np.abs(xe).max())
    assert float(np.abs(xs_s - xe).max()) < tol
    xu, _, _ = uk.rts_smoother(xs, Ps)
    assert float(np.abs(xu - xe).max()) < tol


def _fp_case():
    """filterpy's test_linear_rts style: constant velocity, position measured, plus a
    nonlinear (range) sensor so the unscented transform is not exact."""
    def fx(x, dt):
        return np.array([x[0] + dt * x[1], x[1]])

    def hx(x):
        return np.array([np.sqrt(x[0] ** 2 + 25.0)])

    pts = MerweScaledSigmaPoints(2, alpha=0.3, beta=2.0, kappa=1.0)
    fp = UnscentedKalmanFilter(2, 1, 0.5, hx, fx, pts)
    fp.x, fp.P = np.array([1.0, 0.5]), np.diag([2.0, 0.5])
    fp.Q = Q_discrete_white_noise(2, dt=0.5, var=0.05)
    fp.R = np.array([[0.3]])
    rng = np.random.default_rng(6)
    zs = [np.array([np.sqrt((1 + 0.5 * 0.5 * k) ** 2 + 25) + 0.5 * rng.standard_normal()]) for k in range(30)]
    return fp, fx, hx, zs


@pytest.mark.parametrize("cls", [UKF, SRUKF])
def test_batch_filter_and_rts_smoother_match_filterpy(cls):
    fp, fx, hx, zs = _fp_case()
    fx_, fP = fp.batch_filter(zs)
    sx, sP, sK = fp.rts_smoother(fx_, fP)
    flt = cls(fx, hx, fp.Q, fp.R, [1.0, 0.5], np.diag([2.0, 0.5]), alpha=0.3, kappa=1.0, dt=0.5,
              vectorize=False)
    xs, Ps = flt.batch_filter(zs)
    xs_s, Ps_s, Ks = flt.rts_smoother(xs, Ps)
    errs = [_err(xs, fx_), _err(Ps, fP), _err(xs_s, sx), _err(Ps_s, sP), _err(Ks, sK)]
    assert max(errs) < 1e-8, errs


def test_batch_filter_with_per_step_R_and_inputs():
    zs = _zs(10, missing=())
    Rs = [R * (1 + k) for k in range(10)]
    us = [np.full(4, 0.01 * k) for k in range(10)]
    fu = lambda X, u: X @ F.T + u                                        # noqa: E731
    a = UKF(fu, h_lin, Q, R, X0, P0)
    xs, Ps = a.batch_filter(zs, us=us, Rs=Rs)
    b = UKF(fu, h_lin, Q, R, X0, P0)
    for z, u, r in zip(zs, us, Rs):
        b.predict(u)
        b.update(z, R=r)
    np.testing.assert_array_equal(xs[-1], b.x)
    with pytest.raises(ShapeError, match="Rs has 3 entries"):
        a.batch_filter(zs, Rs=Rs[:3])
    with pytest.raises(ShapeError, match="xs must have shape"):
        a.rts_smoother(xs[:, :2], Ps)
