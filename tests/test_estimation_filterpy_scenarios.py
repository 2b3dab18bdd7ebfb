"""filterpy's own UKF scenarios, run through our UKF and SRUKF (issue 25).

Ported from rlabbe/filterpy ``filterpy/kalman/tests/test_ukf.py``
(test_linear_1d, test_linear_2d_merwe, test_batch_missing_data,
test_linear_rts, test_radar, test_rts, test_circle, two_radar) and
``filterpy/examples/bearing_only.py`` (rewritten for the current filterpy
API), plus range-bearing across +-pi with ``residual_z``. Our filters take
filterpy's per-state ``fx(x, dt)`` and ``hx(x)`` unchanged
(``vectorize=False``, ``dt=...``), filterpy's singular Q as it comes, and the
scenario's settings (``kf.R = 10``, ``kf.P *= 100`` written as assignment).

Julier's sigma points with kappa are Merwe's scaled points with alpha = 1,
beta = 0 and the same kappa (same points, W0 = kappa/(n + kappa) for mean and
covariance), which is how they are given to our filters.

Oracles: filterpy itself, to 1e-8 relative (each array against its largest
entry), and the exact Kalman filter / RTS smoother where the model is linear.
The measurements come from a seeded Generator (the originals use the global
numpy seed); both libraries see the same ones.
"""

from __future__ import annotations

from math import atan2, cos, radians, sin

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import JulierSigmaPoints, KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

from t2biped.estimation import SRUKF, UKF

RTOL = 1e-8
OURS = [UKF, SRUKF]


def rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.abs(a - b).max() / np.abs(b).max())


def ours_like(cls, fp: UnscentedKalmanFilter, fx, hx, ut: dict, **kw):
    """Our filter with filterpy filter ``fp``'s current state, noise and functions."""
    return cls(fx, hx, fp.Q, fp.R, fp.x, fp.P, dt=fp._dt, vectorize=False, **ut, **kw)


def run_both(fp, flt, zs):
    """predict/update both through zs; the worst relative differences of x and P."""
    wx = wP = 0.0
    for z in zs:
        fp.predict()
        fp.update(z)
        flt.predict()
        flt.update(z)
        wx, wP = max(wx, rel(flt.x, fp.x)), max(wP, rel(flt.P, fp.P))
    return wx, wP


def kalman_rts(F, H, Q, R, x, P, zs):
    """Exact linear Kalman filter (None: no update) and RTS smoother."""
    xs, Ps, xp, Pp = [], [], [], []
    for z in zs:
        x, P = F @ x, F @ P @ F.T + Q
        xp.append(x)
        Pp.append(P)
        if z is not None:
            S = H @ P @ H.T + R
            K = np.linalg.solve(S, H @ P).T
            x, P = x + K @ (np.atleast_1d(z) - H @ x), P - K @ S @ K.T
            P = 0.5 * (P + P.T)
        xs.append(x)
        Ps.append(P)
    xs_s, Ps_s = list(xs), list(Ps)
    for k in range(len(zs) - 2, -1, -1):
        G = np.linalg.solve(Pp[k + 1], F @ Ps[k]).T
        xs_s[k] = xs[k] + G @ (xs_s[k + 1] - xp[k + 1])
        Ps_s[k] = Ps[k] + G @ (Ps_s[k + 1] - Pp[k + 1]) @ G.T
    return np.array(xs), np.array(Ps), np.array(xs_s), np.array(Ps_s)


# --- test_linear_1d: singular Q = [[0, 0], [0, .001]] --------------------------------------

def _cv_fx(x, dt):
    return np.array([[1.0, dt], [0, 1]]) @ x


@pytest.mark.parametrize("cls", OURS)
def test_linear_1d(cls):
    rng = np.random.default_rng(0)
    dt = 0.1
    fp = UnscentedKalmanFilter(dim_x=2, dim_z=1, dt=dt, fx=_cv_fx, hx=lambda x: np.array([x[0]]),
                               points=MerweScaledSigmaPoints(2, .1, 2., -1))
    fp.x = np.array([1.0, 2.0])
    fp.P = np.array([[1, 1.1], [1.1, 3]])
    fp.R *= 0.05
    fp.Q = np.array([[0., 0], [0., .001]])
    flt = ours_like(cls, fp, _cv_fx, lambda x: np.array([x[0]]), dict(alpha=.1, beta=2., kappa=-1))
    zs = [np.array([2.0])] + [np.array([i + rng.standard_normal() * 0.1]) for i in range(50)]
    F = np.array([[1.0, dt], [0, 1]])
    kx, kP, _, _ = kalman_rts(F, np.array([[1.0, 0]]), fp.Q, fp.R, fp.x, fp.P, zs)
    ex = eP = 0.0
    wx, wP = 0.0, 0.0
    for k, z in enumerate(zs):
        fp.predict()
        fp.update(z)
        flt.predict()
        flt.update(z)
        wx, wP = max(wx, rel(flt.x, fp.x)), max(wP, rel(flt.P, fp.P))
        ex, eP = max(ex, rel(flt.x, kx[k])), max(eP, rel(flt.P, kP[k]))
    assert wx < RTOL and wP < RTOL, (wx, wP)
    assert ex < RTOL and eP < RTOL, (ex, eP)


# --- test_linear_2d_merwe and test_batch_missing_data: batch_filter, rts_smoother ------------

def _fx4(x, dt):
    F = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=float)
    return F @ x


def _hx4(x):
    return np.array([x[0], x[2]])


@pytest.mark.parametrize("cls", OURS)
@pytest.mark.parametrize("missing", [False, True])
def test_linear_2d_batch_and_rts(cls, missing):
    rng = np.random.default_rng(1)
    dt = 0.1
    fp = UnscentedKalmanFilter(dim_x=4, dim_z=2, dt=dt, fx=_fx4, hx=_hx4,
                               points=MerweScaledSigmaPoints(4, .1, 2., -1))
    fp.x = np.array([-1., 1., -1., 1])
    fp.P *= 0.0001 if missing else 1.1
    flt = ours_like(cls, fp, _fx4, _hx4, dict(alpha=.1, beta=2., kappa=-1))
    zs = [np.array([i + rng.standard_normal() * 0.1, i + rng.standard_normal() * 0.1]) for i in range(20)]
    if missing:
        zs[2] = None
    F = _fx4(np.eye(4), dt)
    kx, kP, ksx, ksP = kalman_rts(F, np.array([[1.0, 0, 0, 0], [0, 0, 1, 0]]), fp.Q, fp.R, fp.x, fp.P, zs)
    Ms, Ps = fp.batch_filter(zs)
    xs, Ps_ours = flt.batch_filter(zs)
    assert rel(xs, Ms) < RTOL and rel(Ps_ours, Ps) < RTOL
    assert rel(xs, kx) < RTOL and rel(Ps_ours, kP) < RTOL
    if not missing:                          # filterpy's smoother cannot take the None step's Ps? it can
        sx, sP, _ = fp.rts_smoother(Ms, Ps, dts=dt)
        ox, oP, _ = flt.rts_smoother(xs, Ps_ours, dts=dt)
        assert rel(ox, sx) < RTOL and rel(oP, sP) < RTOL
        assert rel(ox, ksx) < 1e-10 and rel(oP, ksP) < 1e-10


# --- test_linear_rts: a 1e-8 sensor (R = 1e-16) ----------------------------------------------

@pytest.mark.parametrize("cls", OURS)
def test_linear_rts(cls):
    rng = np.random.default_rng(2)
    dt, sig_t, sig_o, N = 1.0, .1, 1e-8, 50
    F, H = np.array([[1., dt], [.0, 1]]), np.array([[1., .0]])
    X_obs = np.array([i + 1 + rng.normal(scale=sig_o) for i in range(N)])
    oc = np.ones((1, 1)) * sig_o**2
    tc = Q_discrete_white_noise(dim=2, dt=dt, var=sig_t**2)
    fp = UnscentedKalmanFilter(dim_x=2, dim_z=1, dt=dt, hx=lambda x: H @ x, fx=_cv_fx,
                               points=MerweScaledSigmaPoints(n=2, alpha=.1, beta=2., kappa=1))
    fp.x, fp.R, fp.Q = np.array([0., 1.]), np.copy(oc), np.copy(tc)
    flt = ours_like(cls, fp, _cv_fx, lambda x: H @ x, dict(alpha=.1, beta=2., kappa=1))
    mu, cov = flt.batch_filter(X_obs)
    xs, Ps, _ = flt.rts_smoother(mu, cov)
    kx, kP, ksx, ksP = kalman_rts(F, H, tc, oc, np.array([0., 1.]), np.eye(2), list(X_obs))
    # the filterpy test's own check (against its linear KF): atol 1e-7 position, 1e-6 velocity
    assert np.allclose(xs[:, 0], ksx[:, 0], atol=1e-7) and np.allclose(xs[:, 1], ksx[:, 1], atol=1e-6)
    # against the exact filter and smoother, relative to each array's largest entry. The
    # position variance is ~1e-16 next to O(1e-2) for the velocity: cond(P) ~ 1e14, and the
    # rounding bound eps cond(P) is far above what is seen (3e-14 means, 1.5e-10 smoothed P).
    assert rel(mu, kx) < RTOL and rel(cov, kP) < RTOL
    assert rel(xs, ksx) < RTOL and rel(Ps, ksP) < RTOL
    # filterpy itself: where its Cholesky of P (1e-16 next to 1e-2, W0c < 0) succeeds, equal
    try:
        mu_fp, cov_fp = fp.batch_filter(X_obs)
        x_fp, _, _ = fp.rts_smoother(mu_fp, cov_fp)
    except np.linalg.LinAlgError:        # seen here (scipy 1.17, OpenBLAS 0.3.31) for every seed tried
        return
    assert rel(mu, mu_fp) < RTOL and rel(xs, x_fp) < RTOL


# --- test_radar and test_rts: Julier points, scalar R, P *= 100 --------------------------------

def _radar_fx(x, dt):
    A = np.eye(3) + dt * np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]])
    return A @ x


def _radar_hx(x):
    return [np.sqrt(x[0] ** 2 + x[2] ** 2)]


def _radar_ranges(dt, n, rng):
    x, rs = 0.0, []
    for _ in range(n):
        vel = 100 + 5 * rng.standard_normal()
        alt = 1000 + 10 * rng.standard_normal()
        x += vel * dt
        rs.append((x**2 + alt**2) ** .5 + x * 0.05 * rng.standard_normal())
    return rs


@pytest.mark.parametrize("cls", OURS)
@pytest.mark.parametrize("kappa", [0.0, 1.0])                   # test_radar, test_rts
def test_radar_and_rts(cls, kappa):
    dt = 0.05
    t = np.arange(0, 20 + dt, dt)
    rs = _radar_ranges(dt, len(t), np.random.default_rng(200))
    fp = UnscentedKalmanFilter(3, 1, dt, fx=_radar_fx, hx=_radar_hx, points=JulierSigmaPoints(n=3, kappa=kappa))
    fp.Q *= 0.01
    fp.R = 10
    fp.x = np.array([0., 90., 1100.])
    fp.P *= 100.
    flt = cls(_radar_fx, _radar_hx, 0.01 * np.eye(3), 10, [0., 90., 1100.], 100 * np.eye(3),
              alpha=1.0, beta=0.0, kappa=kappa, dt=dt, vectorize=False)
    wx = wP = wm = 0.0
    for r in rs:
        fp.predict()
        fp.update(z=[r])
        flt.predict()
        flt.update(r)                                          # a scalar z: the measurement is 1-D
        wx, wP = max(wx, rel(flt.x, fp.x)), max(wP, rel(flt.P, fp.P))
        wm = max(wm, abs(flt.mahalanobis / fp.mahalanobis - 1))
    assert wx < RTOL and wP < RTOL and wm < RTOL, (wx, wP, wm)
    # test_rts: batch_filter from the start, then the smoother with Qs
    fp.x, fp.P = np.array([0., 90., 1100.]), np.eye(3) * 100
    flt.x, flt.P = [0., 90., 1100.], np.eye(3) * 100
    M, P = fp.batch_filter(rs)
    M_o, P_o = flt.batch_filter(rs)
    assert rel(M_o, M) < RTOL and rel(P_o, P) < RTOL
    M2, P2, K = fp.rts_smoother(Xs=M, Ps=P, Qs=[fp.Q] * len(t))
    M2o, P2o, Ko = flt.rts_smoother(M_o, P_o, Qs=[flt.Q] * len(t))
    assert rel(M2o, M2) < RTOL and rel(P2o, P2) < RTOL and rel(Ko, K) < RTOL


# --- test_circle: Q with zeros on the diagonal, set by item in filterpy --------------------------

def _circle_hx(x):
    return np.array([cos(radians(x[1])) * x[0], sin(radians(x[1])) * x[0]])


def _circle_fx(x, dt):
    return np.array([x[0], x[1] + x[2], x[2]])


@pytest.mark.parametrize("cls", OURS)
def test_circle(cls):
    rng = np.random.default_rng(3)
    std_noise, steps = .1, 12000
    fp = UnscentedKalmanFilter(dim_x=3, dim_z=2, dt=.01, hx=_circle_hx, fx=_circle_fx,
                               points=JulierSigmaPoints(n=3, kappa=0.))
    fp.x = np.array([50., 90., 0])
    fp.P *= 100
    fp.R = np.eye(2) * (std_noise**2)
    fp.Q = np.eye(3) * .001
    fp.Q[0, 0] = 0
    fp.Q[2, 2] = 0
    Q = np.eye(3) * .001                                      # ours: Q is read-only, build it, then assign
    Q[0, 0] = Q[2, 2] = 0
    flt = cls(_circle_fx, _circle_hx, Q, np.eye(2) * std_noise**2, [50., 90., 0], 100 * np.eye(3),
              alpha=1.0, beta=0.0, kappa=0.0, dt=.01, vectorize=False)
    zs = []
    for t in range(steps):
        a = t / 30 + 90
        zs.append(np.array([cos(radians(a)) * 50. + rng.standard_normal() * std_noise,
                            sin(radians(a)) * 50. + rng.standard_normal() * std_noise]))
    wx, wP = run_both(fp, flt, zs)
    assert wx < RTOL and wP < RTOL, (wx, wP)


# --- bearing_only.py (current filterpy API): a scalar hx, scalar z ----------------------------

@pytest.mark.parametrize("cls", OURS)
def test_bearing_only(cls):
    rng = np.random.default_rng(4)
    dt, platform_pos = 0.1, (0, 20)

    def fx(x, dt):
        return np.array([x[0] + x[1], x[1]])

    def hx(x):
        return atan2(platform_pos[1], x[0] - platform_pos[0])

    fp = UnscentedKalmanFilter(2, 1, dt, hx=lambda x: np.array([hx(x)]), fx=fx,   # filterpy needs an array
                               points=JulierSigmaPoints(2, kappa=0.))
    fp.Q = Q_discrete_white_noise(2, dt, .1)
    flt = cls(fx, hx, Q_discrete_white_noise(2, dt, .1), 1.0, np.zeros(2), np.eye(2),
              alpha=1.0, beta=0.0, kappa=0.0, dt=dt, vectorize=False)
    zs = [hx([i + rng.standard_normal() * .1, 0]) + rng.standard_normal() for i in range(300)]
    wx, wP = run_both(fp, flt, zs)
    assert wx < RTOL and wP < RTOL, (wx, wP)


# --- two_radar: two range-bearing stations, batch_filter + rts_smoother ------------------------

@pytest.mark.parametrize("cls", OURS)
def test_two_radar(cls):
    rng = np.random.default_rng(5)
    dt, vx, vy = 1., 0.1, 0.1
    stations = (np.array([0.0, 0.0]), np.array([200.0, 0.0]))
    range_std, bearing_std = 0.001, 1. / 1000

    def reading_of(pos, ac):
        diff = pos - np.asarray(ac)
        return np.linalg.norm(diff), atan2(diff[1], diff[0])

    def hx(x):
        r1, b1 = reading_of(stations[0], (x[0], x[2]))
        r2, b2 = reading_of(stations[1], (x[0], x[2]))
        return np.array([r1, b1, r2, b2])

    def fx(x, dt):
        x_est = x.copy()
        x_est[0] += x[1] * dt
        x_est[2] += x[3] * dt
        return x_est

    pos, vel, zs = np.array([100.0, 100.0]), np.array([vx * dt, vy * dt]), []
    for _ in range(300):
        pos = pos + vel + rng.standard_normal() * 0.00000002
        z = []
        for st in stations:
            r, b = reading_of(st, pos)
            z += [r + rng.standard_normal() * range_std, b + rng.standard_normal() * bearing_std]
        zs.append(np.array(z))
    R = np.diag([range_std**2, bearing_std**2, range_std**2, bearing_std**2])
    q = Q_discrete_white_noise(2, var=0.0002, dt=dt)
    Q = np.zeros((4, 4))
    Q[0:2, 0:2] = Q[2:4, 2:4] = q
    fp = UnscentedKalmanFilter(dim_x=4, dim_z=4, dt=dt, hx=hx, fx=fx, points=JulierSigmaPoints(4, kappa=0))
    fp.x, fp.R, fp.Q, fp.P = np.array([100, vx, 100, vy]), R, Q, np.diag([.1, 0.01, .1, 0.01])
    flt = ours_like(cls, fp, fx, hx, dict(alpha=1.0, beta=0.0, kappa=0.0))
    xs_fp, Ps_fp = fp.batch_filter(zs)
    ms_fp, Pms_fp, _ = fp.rts_smoother(xs_fp, Ps_fp)
    xs, Ps = flt.batch_filter(zs)
    ms, Pms, _ = flt.rts_smoother(xs, Ps)
    errs = [rel(xs, xs_fp), rel(Ps, Ps_fp), rel(ms, ms_fp), rel(Pms, Pms_fp)]
    assert max(errs) < RTOL, errs


# --- range-bearing with the bearing across +-pi: residual_z -------------------------------------

def _rb_hx(x):
    return np.array([np.hypot(x[0], x[2]), atan2(x[2], x[0])])


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _residual_rb(a, b):
    y = np.subtract(a, b)
    y[1] = _wrap(y[1])
    return y


def _residual_rb_batched(A, b):
    Y = A - b
    Y[:, 1] = _wrap(Y[:, 1])
    return Y


BEARING_STD = 0.001


def _rb_case(seed=1, steps=60):
    """A target passing behind the sensor, from (-40, 20) down to (-40, -40): the
    bearing jumps from +pi to -pi at step 20."""
    rng = np.random.default_rng(seed)
    dt = 1.0
    x = np.array([-40.0, 0.0, 20.0, -1.0])
    truth, zs = [], []
    for _ in range(steps):
        x = _fx4(x, dt)
        truth.append(x.copy())
        z = _rb_hx(x) + rng.standard_normal(2) * np.array([0.5, BEARING_STD])
        z[1] = _wrap(z[1])
        zs.append(z)
    return np.array(truth), zs


@pytest.mark.parametrize("cls", OURS)
@pytest.mark.parametrize("vectorize", [False, True])
def test_range_bearing_across_pi_with_residual_z(cls, vectorize):
    truth, zs = _rb_case()
    R = np.diag([0.5**2, BEARING_STD**2])
    Q = Q_discrete_white_noise(2, dt=1.0, var=0.01, block_size=2)
    x0, P0 = np.array([-39.0, 0.0, 20.5, -0.9]), np.diag([4.0, 0.5, 4.0, 0.5])
    pts = MerweScaledSigmaPoints(4, alpha=0.5, beta=2.0, kappa=0.0)

    def make_fp(**hooks):
        fp = UnscentedKalmanFilter(4, 2, 1.0, hx=_rb_hx, fx=_fx4, points=pts, **hooks)
        fp.x, fp.P, fp.Q, fp.R = x0.copy(), P0.copy(), Q.copy(), R.copy()
        return fp

    hooks = dict(residual_z=_residual_rb) if not vectorize else dict(residual_z=_residual_rb_batched)
    if vectorize:
        flt = cls(lambda X, dt: X @ _fx4(np.eye(4), dt).T,
                  lambda X: np.column_stack([np.hypot(X[:, 0], X[:, 2]), np.arctan2(X[:, 2], X[:, 0])]),
                  Q, R, x0, P0, alpha=0.5, beta=2.0, kappa=0.0, dt=1.0, **hooks)
    else:
        flt = cls(_fx4, _rb_hx, Q, R, x0, P0, alpha=0.5, beta=2.0, kappa=0.0, dt=1.0, vectorize=False, **hooks)
    fp = make_fp(residual_z=_residual_rb)
    wx, wP = run_both(fp, flt, zs)
    assert wx < RTOL and wP < RTOL, (wx, wP)
    # without the hook the bearing's 2 pi jump wrecks both libraries' estimates
    def worst_error(g):
        err = 0.0
        try:
            for k, z in enumerate(zs):
                g.predict()
                g.update(z)
                if k >= 5:
                    err = max(err, float(np.hypot(*(g.x[[0, 2]] - truth[k, [0, 2]]))))
        except np.linalg.LinAlgError:                          # filterpy's Cholesky may give up
            return np.inf
        return err

    err_hook = worst_error(cls(_fx4, _rb_hx, Q, R, x0, P0, alpha=0.5, beta=2.0, kappa=0.0, dt=1.0,
                               vectorize=False, residual_z=_residual_rb))
    err_naive = worst_error(cls(_fx4, _rb_hx, Q, R, x0, P0, alpha=0.5, beta=2.0, kappa=0.0, dt=1.0,
                                vectorize=False))
    err_fp_hook, err_fp_naive = worst_error(make_fp(residual_z=_residual_rb)), worst_error(make_fp())
    assert err_hook < 1.0 and err_fp_hook == pytest.approx(err_hook, rel=1e-6)
    assert err_naive > 100 * err_hook and err_fp_naive > 100 * err_hook, (err_hook, err_naive, err_fp_naive)
