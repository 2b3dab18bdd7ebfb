"""The estimators on the biped's process model (t2biped.dynamics.process), and the benchmark."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.stats import chi2

from t2biped.dynamics.process import BipedProcess, MeasurementModel
from t2biped.estimation import EKF, SRUKF, UKF
from t2biped.estimation.bench import format_report, run_benchmark

Q_REF = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2])
N_SAMPLES = 41  # one walk cycle of the paper (k = 1..41)


@pytest.fixture(scope="module")
def biped_run():
    """Truth under a computed-torque loop around a bent pose, the paper's noise
    w, v ~ N(0, 1e-3 I); torques and measurements for the filters."""
    proc = BipedProcess()
    model, data = proc.model, proc.model.createData()
    rng = np.random.default_rng(7)
    Q = R = 1e-3 * np.eye(12)
    x = np.concatenate([Q_REF, np.zeros(6)])
    xs, taus, ys = [], [], []
    for _ in range(N_SAMPLES):
        q, v = x[:6], x[6:]
        tau = pin.rnea(model, data, q, v, 25.0 * (Q_REF - q) - 10.0 * v)
        x = proc(x, tau) + rng.multivariate_normal(np.zeros(12), Q)
        xs.append(x)
        taus.append(tau)
        ys.append(x + rng.multivariate_normal(np.zeros(12), R))
    return proc, np.array(xs), np.array(taus), np.array(ys), Q, R


@pytest.mark.parametrize("selection", [None, list(range(6))], ids=["y=x", "angles-only"])
def test_srukf_equals_ukf_on_the_biped(biped_run, selection) -> None:
    proc, xs, taus, ys, Q, R = biped_run
    meas = MeasurementModel(selection)
    Rm = R[: meas.dim_z, : meas.dim_z]
    x0, P0 = np.concatenate([Q_REF, np.zeros(6)]), 1e-3 * np.eye(12)
    sr, uk = SRUKF(proc, meas, Q, Rm, x0, P0), UKF(proc, meas, Q, Rm, x0, P0)
    worst_x = worst_P = 0.0
    for tau, y in zip(taus, ys):
        y = meas(y) if selection is not None else y
        for flt in (sr, uk):
            flt.predict(tau)
        worst_x = max(worst_x, np.abs(sr.x_prior - uk.x_prior).max())
        for flt in (sr, uk):
            flt.update(y)
        worst_x = max(worst_x, np.abs(sr.x - uk.x).max())
        worst_P = max(worst_P, np.abs(sr.P - uk.P).max() / np.abs(uk.P).max())
    assert worst_x < 1e-9 and worst_P < 1e-9, (worst_x, worst_P)
    assert sr.n_recoveries == 0


def test_filters_track_the_biped(biped_run) -> None:
    """The estimate beats the raw measurement (RMSE), for SRUKF and the EKF
    with the analytic Jacobian of the integrator."""
    proc, xs, taus, ys, Q, R = biped_run
    meas = MeasurementModel()
    x0, P0 = np.concatenate([Q_REF, np.zeros(6)]), 1e-3 * np.eye(12)
    flts = {"SRUKF": SRUKF(proc, meas, Q, R, x0, P0),
            "EKF": EKF(proc, meas, Q, R, x0, P0, F_jac=proc.state_jacobian, H_jac=meas.jacobian)}
    err = {k: [] for k in flts}
    for tau, y, xt in zip(taus, ys, xs):
        for name, flt in flts.items():
            flt.predict(tau)
            flt.update(y)
            err[name].append(flt.x - xt)
    rmse_meas = np.sqrt(np.mean((ys - xs) ** 2))
    for name in flts:
        rmse = np.sqrt(np.mean(np.square(err[name])))
        assert rmse < 0.9 * rmse_meas, (name, rmse, rmse_meas)


def test_srukf_nees_consistent_on_the_biped() -> None:
    """Monte Carlo NEES of the SRUKF on the biped (paper's noise, y = x + v):
    the per-sample run average stays inside its 95 % chi-square bounds."""
    proc, meas = BipedProcess(), MeasurementModel()
    model, data = proc.model, proc.model.createData()
    Q = R = 1e-3 * np.eye(12)
    x0, P0 = np.concatenate([Q_REF, np.zeros(6)]), 1e-3 * np.eye(12)
    runs = 20
    E = np.empty((runs, N_SAMPLES))
    for r in range(runs):
        rng = np.random.default_rng(100 + r)
        x = x0 + rng.multivariate_normal(np.zeros(12), P0)
        flt = SRUKF(proc, meas, Q, R, x0, P0)
        for k in range(N_SAMPLES):
            q, v = x[:6], x[6:]
            tau = pin.rnea(model, data, q, v, 25.0 * (Q_REF - q) - 10.0 * v)
            x = proc(x, tau) + rng.multivariate_normal(np.zeros(12), Q)
            flt.predict(tau)
            flt.update(x + rng.multivariate_normal(np.zeros(12), R))
            e = x - flt.x
            E[r, k] = e @ np.linalg.solve(flt.P, e)
    lo, hi = chi2.ppf([0.025, 0.975], runs * 12) / runs
    per_sample = E.mean(axis=0)
    assert np.mean((per_sample > lo) & (per_sample < hi)) >= 0.85, (per_sample.min(), per_sample.max())
    lo_all, hi_all = chi2.ppf([0.0005, 0.9995], E.size * 12) / E.size
    assert lo_all < E.mean() < hi_all, E.mean()


def test_benchmark_runs_and_reports() -> None:
    result = run_benchmark(repeats=3, seed=1, rounds=1)
    for sec in ("linear12", "biped"):
        for name in ("SRUKF", "UKF", "EKF", "PF"):
            t = result[sec]["filters"][name]
            assert t["steps"] >= 1 and t["us_median"] > 0
    assert result["linear12"]["agreement"]["max_abs_dx_filterpy_SRUKF_UKF"] < 1e-9
    assert result["biped"]["cost"]["aba_per_state_per_step"] == 12
    text = format_report(result)
    for word in ("SRUKF", "filterpy UKF", "biped", "Targets"):
        assert word in text
