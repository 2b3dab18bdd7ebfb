"""The process model's Runge-Kutta steps (einsum stage sums into per-call buffers, ABA written into
K in place) against a plain reference implementation: the same numbers bit for bit, and a state's
numbers independent of its batch."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.dynamics.process import TABLEAUS, BipedProcess
from t2biped.robot.model import stance_model


def _reference_step(model: pin.Model, tableau, dt: float, substeps: int, X: np.ndarray,
                    U: np.ndarray) -> np.ndarray:
    """The textbook explicit RK step, one state at a time with ``pin.aba``: stage sums term by
    term in j (``w_0 K_0``, then ``+ w_j K_j`` for every nonzero weight), then x + sum."""
    data = model.createData()
    h = dt / substeps
    out = np.empty_like(X)
    for n, (x0, u) in enumerate(zip(X, U)):
        x = x0.copy()
        for _ in range(substeps):
            K = []
            for i in range(tableau.stages):
                xi = x
                terms = [(h * tableau.a[i, j], K[j]) for j in range(i) if h * tableau.a[i, j]]
                if terms:
                    acc = terms[0][0] * terms[0][1]
                    for w, k in terms[1:]:
                        acc = acc + w * k
                    xi = x + acc
                K.append(np.concatenate([xi[6:], pin.aba(model, data, xi[:6], xi[6:], u)]))
            acc = None
            for w, k in zip(h * tableau.b, K):
                if w:
                    acc = w * k if acc is None else acc + w * k
            x = x + acc
        out[n] = x
    return out


def _gait_states(model: pin.Model, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n bent single-support states about q = [0.1, -0.3, 0.2, -0.3, 0.5, -0.2] rad with joint rates
    ~N(0, 1) rad/s, and the compensating torque RNEA(q, qd, 0) plus ~N(0, 0.1) N m (a walking
    robot's states: the map stays smooth over one sample)."""
    rng = np.random.default_rng(5)
    data = model.createData()
    q = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2]) + 0.05 * rng.standard_normal((n, 6))
    v = rng.standard_normal((n, 6))
    U = np.array([pin.rnea(model, data, q[i], v[i], np.zeros(6)) for i in range(n)])
    return np.concatenate([q, v], axis=1), U + 0.1 * rng.standard_normal((n, 6))


@pytest.mark.parametrize("integrator, substeps", [("dp5", 2), ("dp5", 4), ("rk4", 2), ("rk6", 1), ("euler", 3)])
def test_batched_steps_equal_the_reference(integrator: str, substeps: int) -> None:
    """Against the reference with the per-state ``pin.aba`` backend ("loop"): bit for bit; with the
    pool backend (``abaInParallel``, whose ABA rounds a few ulps differently from ``pin.aba``):
    to 1e-12 relative."""
    model = stance_model()
    X, U = _gait_states(model, 9)
    want = _reference_step(model, TABLEAUS[integrator], 0.025, substeps, X, U)
    loop = BipedProcess(model, integrator=integrator, substeps=substeps, aba_backend="loop")
    np.testing.assert_array_equal(loop(X, U), want)
    if hasattr(pin, "abaInParallel"):
        pool = BipedProcess(model, integrator=integrator, substeps=substeps, aba_backend="pool")
        np.testing.assert_allclose(pool(X, U), want, rtol=1e-12, atol=1e-12)
        assert pool.n_aba_calls == 9 * TABLEAUS[integrator].stages * substeps == loop.n_aba_calls


def test_a_state_alone_equals_it_in_any_batch() -> None:
    proc = BipedProcess(stance_model())
    X, U = _gait_states(proc.model, 41)
    batch = proc(X, U)
    for i in (0, 13, 40):
        np.testing.assert_array_equal(proc(X[i], U[i]), batch[i])
        np.testing.assert_array_equal(proc(X[i:i + 3], U[i:i + 3])[0], batch[i])
    # one torque for every state (nv,) equals it repeated per state
    np.testing.assert_array_equal(proc(X, U[0]), proc(X, np.repeat(U[:1], 41, axis=0)))
