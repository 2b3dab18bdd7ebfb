"""An independent oracle on a nonlinear model: filterpy's UnscentedKalmanFilter
(per-point loops, its own sigma-point weights) against our SRUKF and UKF,
for several (alpha, beta, kappa), including W0c of either sign."""

import numpy as np
import pytest

from t2biped.estimation import SRUKF, UKF

from test_estimation_filters import P0_NL, Q_NL, R_NL, X0_NL, f_nl, h_nl, simulate

filterpy = pytest.importorskip("filterpy.kalman", reason="filterpy (test extra) is not installed")


@pytest.mark.parametrize("alpha, beta, kappa", [(1.0, 2.0, 0.0), (0.5, 2.0, 1.0), (0.1, 2.0, 0.0), (1.0, 0.0, 0.0)])
def test_srukf_and_ukf_equal_filterpy(alpha, beta, kappa):
    _, ys = simulate(f_nl, h_nl, Q_NL, R_NL, X0_NL, 80, np.random.default_rng(1))
    points = filterpy.MerweScaledSigmaPoints(4, alpha=alpha, beta=beta, kappa=kappa)
    ref = filterpy.UnscentedKalmanFilter(4, 2, 0.05, hx=lambda x: h_nl(x[None])[0],
                                         fx=lambda x, dt: f_nl(x[None], None)[0], points=points)
    ref.x, ref.P, ref.Q, ref.R = X0_NL.copy(), P0_NL.copy(), Q_NL.copy(), R_NL.copy()
    ours = [SRUKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL, alpha=alpha, beta=beta, kappa=kappa),
            UKF(f_nl, h_nl, Q_NL, R_NL, X0_NL, P0_NL, alpha=alpha, beta=beta, kappa=kappa)]
    worst_x = worst_P = 0.0
    for y in ys:
        ref.predict()
        for flt in ours:
            flt.predict()
        ref.update(y)
        for flt in ours:
            flt.update(y)
            worst_x = max(worst_x, np.abs(flt.x - ref.x).max())
            worst_P = max(worst_P, np.abs(flt.P - ref.P).max() / np.abs(ref.P).max())
    assert worst_x < 1e-12 and worst_P < 1e-12, (worst_x, worst_P)
