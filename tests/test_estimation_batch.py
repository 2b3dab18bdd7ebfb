"""Batched filters (t2biped.estimation.batch) against B independent single-run filters.

Oracle: the single-run SRUKF / UKF / EKF (themselves tested against the
exact Kalman filter, filterpy and each other) fed run b's data. Every run
gets its own x0, P0, inputs and measurements, so a mix-up between runs
(a wrong gather, a broadcast over the wrong axis) cannot go unnoticed.
"""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.errors import ShapeError
from t2biped.estimation import EKF, SRUKF, UKF
from t2biped.estimation._batch_linalg import (SUBSTITUTION_MIN_BATCH, cholupdate_batch,
                                              solve_lower_batch, solve_upper_batch)
from t2biped.estimation.batch import BatchEKF, BatchSRUKF, BatchStepError, BatchUKF, jacobian_per_run
from t2biped.estimation.cholupdate import cholupdate, cholupdate_or_refactor

EPS = float(np.finfo(float).eps)
#: Batched and single filters do the same algebra through different kernels (batched
#: solves and einsum against LAPACK and BLAS gemm, which OpenBLAS picks by processor
#: and size), so they round differently: a few ulps per operation. Over <= 10 steps of
#: a 4- or 12-state filter (about n^2 = 16 to 144 roundings per entry, innovation
#: covariances with condition numbers below ~30) that bounds the disagreement of O(1)
#: states by about 10 * 144 * 30 ulps ~ 2**12 * eps ~ 9e-13: a wrong gather or a
#: broadcast over the wrong axis gives O(1e-2) or more.
TOL = 2.0**12 * EPS
#: Central differences turn a difference d in x into d / h in the Jacobian (h ~ fd_step
#: |x|): a coarse fd_step (exact on a linear model anyway) keeps that amplification at
#: 1 / 1e-3, which keeps the finite-difference EKF's disagreement under TOL too.
FD_STEP_LINEAR = 1e-3

# --- linear model with input and partial measurement ---------------------------------
DT = 0.05
A_LIN = np.array([[1.0, DT, 0.0, 0.0], [-DT, 0.98, 0.01, 0.0], [0.0, 0.0, 1.0, DT], [0.02, 0.0, -DT, 0.97]])
B_LIN = np.array([[0.0], [DT], [0.0], [0.5 * DT]])
C_LIN = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.3]])     # m = 2 of n = 4
Q_LIN = 1e-3 * np.eye(4) + 2e-4
R_LIN = np.diag([1e-2, 3e-2])


def rowwise_matmul(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """X @ M.T by elementwise sums: each row's rounding is independent of the number of rows.

    (BLAS picks kernels by size, so X @ M.T on 9 rows and on 99 rows can round a row
    differently; the EKF's finite differences would magnify that by 1 / h ~ 2e5.)
    """
    out = X[:, :1] * M[:, 0]
    for j in range(1, X.shape[1]):
        out = out + X[:, j:j + 1] * M[:, j]
    return out


def f_lin(X: np.ndarray, u) -> np.ndarray:
    """X (N, 4), u None, (1,) or (N, 1)."""
    out = rowwise_matmul(X, A_LIN)
    if u is not None:
        out = out + np.atleast_2d(u) * B_LIN[:, 0]
    return out


def h_lin(X: np.ndarray) -> np.ndarray:
    return rowwise_matmul(X, C_LIN)


def lin_data(B: int, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x0 = rng.normal(0.0, 0.5, (B, 4))
    G = rng.normal(0.0, 0.1, (B, 4, 4))
    P0 = 0.05 * np.eye(4) + G @ np.swapaxes(G, 1, 2)
    U = rng.normal(0.0, 1.0, (steps, B, 1))
    Y = rng.normal(0.0, 0.5, (steps, B, 2))
    return x0, P0, U, Y


def single_runs(make_single, x0, P0, U, Y):
    """Per-run trajectories [(x_prior, P_prior, x_post, P_post)] of independent single filters."""
    out = []
    for b in range(x0.shape[0]):
        flt = make_single(x0[b], P0[b])
        traj = []
        for k in range(U.shape[0]):
            flt.predict(U[k, b])
            xp, Pp = flt.x_prior.copy(), flt.P_prior.copy()
            flt.update(Y[k, b])
            traj.append((xp, Pp, flt.x.copy(), flt.P.copy(), flt.n_recoveries))
        out.append(traj)
    return out


def assert_batch_equals_singles(batch, singles, U, Y) -> None:
    B = batch.n_runs
    for k in range(U.shape[0]):
        batch.predict(U[k])
        xp, Pp = batch.x_prior.copy(), batch.P_prior.copy()
        batch.update(Y[k])
        for b in range(B):
            sxp, sPp, sx, sP, srec = singles[b][k]
            np.testing.assert_allclose(xp[b], sxp, rtol=0, atol=TOL, err_msg=f"x_prior run {b} step {k}")
            np.testing.assert_allclose(Pp[b], sPp, rtol=0, atol=TOL, err_msg=f"P_prior run {b} step {k}")
            np.testing.assert_allclose(batch.x[b], sx, rtol=0, atol=TOL, err_msg=f"x run {b} step {k}")
            np.testing.assert_allclose(batch.P[b], sP, rtol=0, atol=TOL, err_msg=f"P run {b} step {k}")
            assert batch.n_recoveries[b] == srec
    assert (batch.n_predicts == U.shape[0]).all() and (batch.n_updates == U.shape[0]).all()


LIN_FILTERS = {
    "srukf": (lambda x0, P0, **kw: BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, **kw),
              lambda x0, P0, **kw: SRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, **kw)),
    "srukf-literal": (lambda x0, P0: BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, w0_in_qr=False),
                      lambda x0, P0: SRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, w0_in_qr=False)),
    "srukf-alpha0.1": (lambda x0, P0: BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, alpha=0.1),
                       lambda x0, P0: SRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, alpha=0.1)),
    "ukf": (lambda x0, P0: BatchUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0),
            lambda x0, P0: UKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0)),
    # Finite differences turn a 1-ulp difference of x (batched vs single BLAS rounding) into
    # ulp / h in the Jacobian: ~2e-12 at the default h ~ 6e-6. A coarser step (exact on a
    # linear model anyway) keeps the comparison at 1e-12 about the filter's own algebra.
    "ekf-fd": (lambda x0, P0: BatchEKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, fd_step=FD_STEP_LINEAR),
               lambda x0, P0: EKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, fd_step=FD_STEP_LINEAR)),
    "ekf-analytic": (
        lambda x0, P0: BatchEKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0,
                                F_jac=jacobian_per_run(lambda x, u: A_LIN),
                                H_jac=jacobian_per_run(lambda x: C_LIN, takes_input=False)),
        lambda x0, P0: EKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, F_jac=lambda x, u: A_LIN, H_jac=lambda x: C_LIN)),
}


@pytest.mark.parametrize("B", [3, SUBSTITUTION_MIN_BATCH + 1])   # np.linalg.solve and substitution paths
@pytest.mark.parametrize("name", sorted(LIN_FILTERS))
def test_batch_equals_single_runs_linear(name: str, B: int) -> None:
    make_batch, make_single = LIN_FILTERS[name]
    x0, P0, U, Y = lin_data(B, 10, seed=B)
    singles = single_runs(make_single, x0, P0, U, Y)
    assert_batch_equals_singles(make_batch(x0, P0), singles, U, Y)


def test_batch_runs_differ_so_the_comparison_is_meaningful() -> None:
    x0, P0, U, Y = lin_data(3, 10)
    flt = BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0)
    for k in range(10):
        flt.predict(U[k])
        flt.update(Y[k])
    assert np.abs(flt.x[0] - flt.x[1]).max() > 1e-2
    assert np.abs(flt.P[0] - flt.P[1]).max() > 1e-5


def test_batch_srukf_gain_equals_single() -> None:
    x0, P0, U, Y = lin_data(SUBSTITUTION_MIN_BATCH + 2, 3)
    for w0_in_qr in (True, False):
        batch = BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, w0_in_qr=w0_in_qr)
        assert np.isnan(batch.K).all()
        ukfs = [UKF(f_lin, h_lin, Q_LIN, R_LIN, x0[b], P0[b]) for b in range(len(x0))]
        for k in range(3):
            batch.predict(U[k])
            batch.update(Y[k])
            for b, u in enumerate(ukfs):
                u.predict(U[k, b])
                u.update(Y[k, b])
                np.testing.assert_allclose(batch.K[b], u.K, rtol=0, atol=1e-12)
    # the single SRUKF's lazily formed gain (joint update) equals the UKF's too
    sr, uk = SRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0[0], P0[0]), UKF(f_lin, h_lin, Q_LIN, R_LIN, x0[0], P0[0])
    for flt in (sr, uk):
        flt.predict(U[0, 0])
        flt.update(Y[0, 0])
    np.testing.assert_allclose(sr.K, uk.K, rtol=0, atol=1e-12)


# --- the biped process model, y = x + v -----------------------------------------------

@pytest.fixture(scope="module")
def biped():
    from t2biped.dynamics.process import BipedProcess

    return BipedProcess()


def biped_data(proc, B: int, steps: int, seed: int = 1):
    import pinocchio as pin

    rng = np.random.default_rng(seed)
    q_ref = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2])
    x0 = np.concatenate([q_ref, np.zeros(6)]) + rng.normal(0.0, 0.02, (B, 12))
    P0 = np.repeat((1e-3 * np.eye(12))[None], B, axis=0) * rng.uniform(0.5, 2.0, (B, 1, 1))
    data = proc.model.createData()
    U = np.empty((steps, B, 6))
    Y = np.empty((steps, B, 12))
    xt = x0.copy()
    for k in range(steps):
        for b in range(B):
            q, v = xt[b, :6], xt[b, 6:]
            U[k, b] = pin.rnea(proc.model, data, q, v, 25.0 * (q_ref - q) - 10.0 * v)
        xt = proc(xt, U[k]) + rng.normal(0.0, 0.03, (B, 12))
        Y[k] = xt + rng.normal(0.0, 0.03, (B, 12))
    return x0, P0, U, Y


def ident(X: np.ndarray) -> np.ndarray:
    return X


@pytest.mark.parametrize("name", ["srukf", "ukf", "ekf"])
def test_batch_equals_single_runs_biped(biped, name: str) -> None:
    B = SUBSTITUTION_MIN_BATCH   # the substitution path on the real model
    Q, R = 1e-3 * np.eye(12), 1e-3 * np.eye(12)
    x0, P0, U, Y = biped_data(biped, B, 10)
    if name == "srukf":
        make_b, make_s = (lambda: BatchSRUKF(biped, ident, Q, R, x0, P0)), (lambda x, P: SRUKF(biped, ident, Q, R, x, P))
    elif name == "ukf":
        make_b, make_s = (lambda: BatchUKF(biped, ident, Q, R, x0, P0)), (lambda x, P: UKF(biped, ident, Q, R, x, P))
    else:
        make_b = lambda: BatchEKF(biped, ident, Q, R, x0, P0,  # noqa: E731
                                  F_jac=jacobian_per_run(biped.state_jacobian))
        make_s = lambda x, P: EKF(biped, ident, Q, R, x, P, F_jac=biped.state_jacobian)  # noqa: E731
    singles = single_runs(make_s, x0, P0, U, Y)
    calls = biped.n_aba_calls
    batch = make_b()
    assert_batch_equals_singles(batch, singles, U, Y)
    if name != "ekf":   # one model call per predict: all runs and sigma points (n_aba_calls counts states)
        assert biped.n_aba_calls - calls == 10 * B * 25 * biped.aba_calls_per_state


def test_one_process_call_per_predict() -> None:
    calls = []

    def f(X, u):
        calls.append((X.shape, None if u is None else np.shape(u)))
        return f_lin(X, u)

    x0, P0, U, Y = lin_data(5, 1)
    flt = BatchSRUKF(f, h_lin, Q_LIN, R_LIN, x0, P0)
    flt.predict(U[0])
    assert calls == [((5 * 9, 4), (5 * 9, 1))]
    flt.active = np.array([True, False, True, False, False])
    flt.predict(U[0])
    assert calls[1] == ((2 * 9, 4), (2 * 9, 1))


# --- masking ----------------------------------------------------------------------------

@pytest.mark.parametrize("cls", [BatchSRUKF, BatchUKF, BatchEKF])
def test_masked_runs_unchanged_and_active_runs_match_singles(cls) -> None:
    B = SUBSTITUTION_MIN_BATCH + 1
    x0, P0, U, Y = lin_data(B, 6, seed=7)
    mask = np.ones(B, dtype=bool)
    mask[[1, 4, 5]] = False
    single_cls = {BatchSRUKF: SRUKF, BatchUKF: UKF, BatchEKF: EKF}[cls]
    # The default step h ~ 6e-6 would turn the batched solves' 1-ulp differences of x into
    # ulp / h ~ 4e-11 in the EKF's Jacobian (3.9e-12 in x seen on OpenBLAS 0.3.31): not
    # what this test is about (masking), so the EKF takes the coarse step here.
    kw = {"fd_step": FD_STEP_LINEAR} if cls is BatchEKF else {}
    batch = cls(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, **kw)
    singles = [single_cls(f_lin, h_lin, Q_LIN, R_LIN, x0[b], P0[b], **kw) for b in range(B)]
    for k in range(2):    # all active first
        batch.predict(U[k])
        batch.update(Y[k])
        for b, s in enumerate(singles):
            s.predict(U[k, b])
            s.update(Y[k, b])
    frozen = {a: np.array(getattr(batch, a)) for a in ("x", "P", "x_prior", "P_prior", "x_post", "P_post",
                                                        "n_predicts", "n_updates", "n_recoveries")}
    batch.active = mask
    for k in range(2, 6):
        Uk, Yk = U[k].copy(), Y[k].copy()
        Uk[~mask] = np.nan          # masked rows are ignored, even if garbage
        Yk[~mask] = np.nan
        batch.predict(Uk)
        batch.update(Yk)
        for b in np.flatnonzero(mask):
            singles[b].predict(U[k, b])
            singles[b].update(Y[k, b])
    for name, before in frozen.items():
        np.testing.assert_array_equal(np.array(getattr(batch, name))[~mask], before[~mask], err_msg=name)
    for b in np.flatnonzero(mask):
        np.testing.assert_allclose(batch.x[b], singles[b].x, rtol=0, atol=TOL)
        np.testing.assert_allclose(batch.P[b], singles[b].P, rtol=0, atol=TOL)
    assert (batch.n_predicts[mask] == 6).all() and (batch.n_predicts[~mask] == 2).all()
    # nothing active: a no-op
    batch.active = np.zeros(B, dtype=bool)
    x_before = batch.x
    batch.predict(U[0])
    batch.update(Y[0])
    assert batch.x is x_before


# --- recovery per run -----------------------------------------------------------------

def test_cholupdate_batch_recovers_only_the_failing_matrix() -> None:
    rng = np.random.default_rng(3)
    S, n, k = SUBSTITUTION_MIN_BATCH + 1, 5, 3
    G = rng.normal(size=(S, n, n))
    L = np.linalg.cholesky(G @ np.swapaxes(G, 1, 2) + n * np.eye(n))
    X = 0.3 * rng.normal(size=(S, n, k))
    X[4, :, 0] = 2.0 * L[4, :, 0]          # L L^T - X X^T is indefinite for matrix 4 only
    Lp, rec = cholupdate_batch(L, X, -1.0)
    np.testing.assert_array_equal(rec, np.arange(S) == 4)
    for b in range(S):
        expect, r = cholupdate_or_refactor(L[b], X[b], -1.0)
        assert r == (b == 4)
        np.testing.assert_allclose(Lp[b] @ Lp[b].T, expect @ expect.T, rtol=0, atol=1e-12)
        if b != 4:
            np.testing.assert_allclose(Lp[b], cholupdate(L[b], X[b], -1.0), rtol=0, atol=1e-12)
    # the recovered factor is a PD projection: positive diagonal, finite
    assert np.isfinite(Lp[4]).all() and (np.diagonal(Lp[4]) > 0).all()
    # updates (either weight sign of a rank-1) match too
    Lu, ru = cholupdate_batch(L, X[:, :, 0], 0.7)
    assert not ru.any()
    for b in range(S):
        np.testing.assert_allclose(Lu[b], cholupdate(L[b], X[b, :, 0], 0.7), rtol=0, atol=1e-12)


def quad(X: np.ndarray, u) -> np.ndarray:
    """Mildly nonlinear model: with beta << alpha^2 its unscented covariance is indefinite for a wide P."""
    return X + 0.5 * X**2


def test_srukf_downdate_failure_in_one_run_recovers_that_run_only() -> None:
    B, n = 3, 2
    x0 = np.zeros((B, n))
    P0 = np.array([1e-6 * np.eye(n), np.eye(n), 2e-6 * np.eye(n)])   # only run 1 is wide
    Q, R = 1e-4 * np.eye(n), 1e-2 * np.eye(n)
    kw = dict(alpha=1.0, beta=-50.0)                                  # W0c = -50: predict downdates
    batch = BatchSRUKF(quad, ident, Q, R, x0, P0, **kw)
    singles = [SRUKF(quad, ident, Q, R, x0[b], P0[b], **kw) for b in range(B)]
    batch.predict()
    for s in singles:
        s.predict()
    assert [s.n_recoveries for s in singles] == [0, 1, 0]            # the oracle agrees it must fail
    np.testing.assert_array_equal(batch.n_recoveries, [0, 1, 0])
    for b in range(B):
        np.testing.assert_allclose(batch.x[b], singles[b].x, rtol=0, atol=TOL)
        np.testing.assert_allclose(batch.P[b], singles[b].P, rtol=0, atol=TOL)
        np.testing.assert_allclose(batch.S[b], singles[b].sqrtP, rtol=0, atol=1e-10)
    assert np.all(np.diagonal(batch.S, axis1=1, axis2=2) >= 0)


def test_ukf_cholesky_failure_in_one_run_recovers_that_run_only() -> None:
    B, n = 3, 2
    x0 = np.zeros((B, n))
    P0 = np.array([1e-6 * np.eye(n), np.eye(n), 2e-6 * np.eye(n)])
    Q, R = 1e-4 * np.eye(n), 1e-2 * np.eye(n)
    batch = BatchUKF(quad, ident, Q, R, x0, P0, beta=-50.0)
    singles = [UKF(quad, ident, Q, R, x0[b], P0[b], beta=-50.0) for b in range(B)]
    batch.predict()
    batch.update(np.zeros((B, n)))
    for s in singles:
        s.predict()
        s.update(np.zeros(n))
    recs = [s.n_recoveries for s in singles]
    assert recs[1] > 0 and recs[0] == recs[2] == 0
    np.testing.assert_array_equal(batch.n_recoveries, recs)
    for b in range(B):
        np.testing.assert_allclose(batch.x[b], singles[b].x, rtol=0, atol=TOL)
        np.testing.assert_allclose(batch.P[b], singles[b].P, rtol=0, atol=TOL)


# --- failures, NaN, shapes -----------------------------------------------------------

def test_nonfinite_measurement_names_the_run_and_commits_nothing() -> None:
    x0, P0, U, Y = lin_data(4, 1)
    flt = BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0)
    flt.predict(U[0])
    x, P = flt.x, flt.P
    Yb = Y[0].copy()
    Yb[2, 1] = np.nan
    with pytest.raises(BatchStepError, match=r"runs \[2\]") as err:
        flt.update(Yb)
    np.testing.assert_array_equal(err.value.runs, [2])
    assert flt.x is x and np.array_equal(flt.P, P) and (flt.n_updates == 0).all()
    # "skip": run 2 skipped (posterior = prior), the others updated like single filters
    flt = BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0, nonfinite_measurement="skip")
    flt.predict(U[0])
    flt.update(Yb)
    np.testing.assert_array_equal(flt.n_skipped_updates, [0, 0, 1, 0])
    np.testing.assert_array_equal(flt.n_updates, [1, 1, 0, 1])
    np.testing.assert_array_equal(flt.x_post[2], flt.x_prior[2])
    for b in (0, 1, 3):
        s = SRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0[b], P0[b])
        s.predict(U[0, b])
        s.update(Y[0, b])
        np.testing.assert_allclose(flt.x_post[b], s.x, rtol=0, atol=TOL)
    flt.update(None)                     # None: every active run skips
    np.testing.assert_array_equal(flt.n_skipped_updates, [1, 1, 2, 1])


def test_model_nan_in_one_run_names_it() -> None:
    x0, P0, U, Y = lin_data(4, 1)

    def f_bad(X, u):
        out = f_lin(X, u)
        out[X[:, 0] > 10.0] = np.nan      # run 3 lives beyond x = 10
        return out

    x0[3, 0] = 50.0
    for cls in (BatchSRUKF, BatchUKF):
        for kw in ({}, {"w0_in_qr": False}) if cls is BatchSRUKF else ({},):
            flt = cls(f_bad, h_lin, Q_LIN, R_LIN, x0, P0, **kw)
            with pytest.raises(BatchStepError, match="f") as err:
                flt.predict(U[0])
            np.testing.assert_array_equal(err.value.runs, [3])
            assert (flt.n_predicts == 0).all()


def test_bad_shapes_raise_shape_error_naming_the_argument() -> None:
    x0, P0, U, Y = lin_data(3, 1)
    with pytest.raises(ShapeError, match="x0"):
        BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0[0])                 # 1-D without n_runs
    with pytest.raises(ShapeError, match="x0"):
        BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, np.zeros((3, 4, 1)), P0)
    with pytest.raises(ShapeError, match="Q"):
        BatchSRUKF(f_lin, h_lin, np.eye(3), R_LIN, x0, P0)
    with pytest.raises(ShapeError, match="P0"):
        BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0[:2])
    with pytest.raises(ShapeError, match="S0"):
        BatchUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, S0=np.eye(3))
    flt = BatchSRUKF(f_lin, h_lin, Q_LIN, R_LIN, x0, P0)
    with pytest.raises(ShapeError, match="U"):
        flt.predict(np.zeros((2, 1)))
    flt.predict(U[0])
    with pytest.raises(ShapeError, match="Y"):
        flt.update(np.zeros((3, 4)))
    with pytest.raises(ShapeError, match="active"):
        flt.active = np.ones(4, dtype=bool)
    with pytest.raises(ShapeError, match="active"):
        flt.active = np.ones(3)
    # shared x0 with n_runs, shared P0
    flt2 = BatchEKF(f_lin, h_lin, Q_LIN, R_LIN, x0[0], P0[0], n_runs=5)
    assert flt2.x.shape == (5, 4) and flt2.P.shape == (5, 4, 4)
    assert not flt2.x.flags.writeable


@pytest.mark.parametrize("S", [3, SUBSTITUTION_MIN_BATCH + 4])
def test_batched_triangular_solves(S: int) -> None:
    rng = np.random.default_rng(S)
    L = np.tril(rng.normal(size=(S, 6, 6))) + 4 * np.eye(6)
    Bm = rng.normal(size=(S, 6, 3))
    np.testing.assert_allclose(L @ solve_lower_batch(L, Bm), Bm, atol=1e-12)
    U = np.swapaxes(L, 1, 2)
    np.testing.assert_allclose(U @ solve_upper_batch(U, Bm), Bm, atol=1e-12)
