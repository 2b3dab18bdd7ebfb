"""Batched filters are batch-size invariant: run b's numbers, bit for bit, do not
depend on how many runs share the batch nor on b's place in it.

The lockstep Monte Carlo loop (:func:`t2biped.sim.simulate_many`) steps every
seed of a configuration with one batched estimator, and a run must give the
same record alone and in any batch (``simulate(c, s) == simulate_many(c, [.., s, ..])``).
Here: B = 1 against B = 7 and B = 13 at several positions, ~10 predict/update
steps on the biped process model (y = x + v, m = 12), a masked run in the
batch, and the relabel of the support exchange.
"""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.estimation.batch import BatchEKF, BatchSRUKF, BatchUKF, jacobian_per_run

STEPS = 10
Q, R = 1e-3 * np.eye(12), 1e-3 * np.eye(12)


@pytest.fixture(scope="module")
def biped():
    from t2biped.dynamics.process import BipedProcess

    return BipedProcess()


def ident(X: np.ndarray) -> np.ndarray:
    return X


def pool(proc, N: int = 13, seed: int = 3):
    """N runs' own x0, P0, torques and measurements (the biped held near a pose)."""
    import pinocchio as pin

    rng = np.random.default_rng(seed)
    q_ref = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2])
    x0 = np.concatenate([q_ref, np.zeros(6)]) + rng.normal(0.0, 0.02, (N, 12))
    G = rng.normal(0.0, 0.01, (N, 12, 12))
    P0 = 1e-4 * np.eye(12) + G @ np.swapaxes(G, 1, 2)
    data = proc.model.createData()
    U = np.empty((STEPS, N, 6))
    Y = np.empty((STEPS, N, 12))
    xt = x0.copy()
    for k in range(STEPS):
        for b in range(N):
            q, v = xt[b, :6], xt[b, 6:]
            U[k, b] = pin.rnea(proc.model, data, q, v, 25.0 * (q_ref - q) - 10.0 * v)
        xt = np.array([proc(xt[b:b + 1], U[k, b:b + 1])[0] for b in range(N)]) + rng.normal(0.0, 0.03, (N, 12))
        Y[k] = xt + rng.normal(0.0, 0.03, (N, 12))
    return x0, P0, U, Y


def make(name: str, proc, x0, P0):
    if name == "srukf":
        return BatchSRUKF(proc, ident, Q, R, x0, P0)
    if name == "srukf-literal":
        return BatchSRUKF(proc, ident, Q, R, x0, P0, w0_in_qr=False)
    if name == "ukf":
        return BatchUKF(proc, ident, Q, R, x0, P0)
    if name == "ekf-fd":
        return BatchEKF(proc, ident, Q, R, x0, P0)
    return BatchEKF(proc, ident, Q, R, x0, P0, F_jac=jacobian_per_run(proc.state_jacobian),
                    H_jac=lambda X: np.repeat(np.eye(12)[None], len(X), axis=0))


def g_swap(x: np.ndarray) -> np.ndarray:
    """A stand-in for the support exchange: a nonlinear map of one state."""
    return np.concatenate([x[[1, 0, 3, 2, 5, 4]], 0.9 * x[[7, 6, 9, 8, 11, 10]] + 0.01 * np.sin(x[:6])])


def J_swap(x: np.ndarray) -> np.ndarray:
    P = np.eye(6)[[1, 0, 3, 2, 5, 4]]
    J = np.zeros((12, 12))
    J[:6, :6] = P
    J[6:, 6:] = 0.9 * np.eye(6)[[1, 0, 3, 2, 5, 4]]
    J[6:, :6] = 0.01 * np.diag(np.cos(x[:6]))
    return J


def trajectory(name, proc, runs, data, masked=None, relabel_at=4):
    """Per step, the (x_prior, P_prior, x, P) rows of ``runs`` (indices into the pool)
    stepped in one batch; ``masked`` (a position in the batch) is inactive from step 2."""
    x0, P0, U, Y = data
    runs = list(runs)
    flt = make(name, proc, x0[runs], P0[runs])
    out = []
    for k in range(STEPS):
        if masked is not None and k == 2:
            mask = np.ones(len(runs), dtype=bool)
            mask[masked] = False
            flt.active = mask
        Uk, Yk = U[k, runs].copy(), Y[k, runs].copy()
        if masked is not None and k >= 2:
            Uk[masked] = np.nan
            Yk[masked] = np.nan
        flt.predict(Uk)
        xp, Pp = flt.x_prior.copy(), flt.P_prior.copy()
        flt.update(Yk)
        if k == relabel_at:
            flt.relabel([g_swap] * len(runs), [J_swap(x) for x in flt.x], flt.active)
        out.append((xp, Pp, flt.x.copy(), flt.P.copy(), flt.n_recoveries.copy()))
    return out


@pytest.fixture(scope="module")
def data(biped):
    return pool(biped)


NAMES = ["srukf", "srukf-literal", "ukf", "ekf", "ekf-fd"]


@pytest.mark.parametrize("name", NAMES)
def test_run_alone_equals_run_in_any_batch_bit_for_bit(biped, data, name) -> None:
    alone = {r: trajectory(name, biped, [r], data) for r in (0, 3, 6, 12)}
    batches = [list(range(7)), list(range(13)), [12, 6, 3, 0, 5, 1, 2, 4, 7, 8, 9, 10, 11],
               [6, 0, 12, 3, 9, 11, 1]]
    for runs in batches:
        traj = trajectory(name, biped, runs, data)
        for r, ref in alone.items():
            if r not in runs:
                continue
            pos = runs.index(r)
            for k in range(STEPS):
                for a, b in zip(ref[k], traj[k]):
                    np.testing.assert_array_equal(b[pos], a[0], err_msg=f"{name}: run {r} at {pos} of "
                                                  f"{len(runs)}, step {k}")


@pytest.mark.parametrize("name", NAMES)
def test_masked_run_does_not_change_the_others(biped, data, name) -> None:
    runs = list(range(7))
    ref = trajectory(name, biped, runs, data)
    traj = trajectory(name, biped, runs, data, masked=3)
    for k in range(STEPS):
        for a, b in zip(ref[k], traj[k]):
            keep = [i for i in range(7) if i != 3]
            np.testing.assert_array_equal(b[keep], a[keep])
    # the masked run keeps what it had after step 1
    for k in range(2, STEPS):
        np.testing.assert_array_equal(traj[k][2][3], traj[1][2][3])


@pytest.mark.parametrize("name", ["srukf", "ukf", "ekf"])
def test_relabel_equals_single_run_relabel(biped, data, name) -> None:
    from t2biped.estimation import EKF, SRUKF, UKF

    x0, P0, U, Y = data
    runs = [0, 4, 9]
    single = {"srukf": SRUKF, "ukf": UKF, "ekf": EKF}[name]
    flt = make(name, biped, x0[runs], P0[runs])
    mask = np.array([True, False, True])
    before = flt.x.copy(), flt.P.copy()
    Js = [J_swap(x) if m else None for x, m in zip(flt.x, mask)]
    flt.relabel([g_swap, None, g_swap], Js, mask)
    np.testing.assert_array_equal(flt.x[1], before[0][1])
    np.testing.assert_array_equal(flt.P[1], before[1][1])
    for i in (0, 2):
        s = single(biped, ident, Q, R, x0[runs[i]], P0[runs[i]])
        s.relabel(g_swap, J_swap(x0[runs[i]]))
        np.testing.assert_allclose(flt.x[i], s.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(flt.P[i], s.P, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(flt.x_prior[i], flt.x[i])
        np.testing.assert_array_equal(flt.P_post[i], flt.P[i])
        if name == "srukf":
            np.testing.assert_allclose(flt.S[i], s.sqrtP, rtol=0, atol=1e-12)
            assert (np.diagonal(flt.S[i]) >= 0).all() and np.allclose(flt.S[i], np.tril(flt.S[i]), atol=0)
