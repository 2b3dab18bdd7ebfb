"""Discrete biped process model: integrator accuracy, Jacobians, batching."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import RK45, solve_ivp

from t2biped.dynamics.process import TABLEAUS, BipedProcess, MeasurementModel
from t2biped.errors import ParameterError, ShapeError
from t2biped.robot.model import stance_model

Q_NOMINAL = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2])


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return stance_model()


@pytest.fixture(scope="module")
def nominal_points(model):
    """Bent single-support states near the nominal gait pose: rates from 0 to
    gait level (the swing leg moves at ~1-2 rad/s in a 1 s step), with the
    gravity-and-Coriolis-compensating torque tau = RNEA(q, v, 0)."""
    data = model.createData()
    rng = np.random.default_rng(0)
    pts = []
    for scale_q, scale_v in [(0.0, 0.0), (0.0, 0.1), (0.05, 0.3), (0.1, 0.5),
                             (0.1, 1.0), (0.1, 1.0), (0.1, 1.5), (0.1, 2.0)]:
        q = Q_NOMINAL + scale_q * rng.standard_normal(6)
        v = scale_v * rng.standard_normal(6)
        pts.append((np.concatenate([q, v]), pin.rnea(model, data, q, v, np.zeros(6))))
    return pts


def dop853_step(model, x, tau, dt):
    data = model.createData()

    def rhs(t, z):
        return np.concatenate([z[6:], pin.aba(model, data, z[:6], z[6:], tau)])

    sol = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


@pytest.fixture(scope="module")
def references(model, nominal_points):
    return [dop853_step(model, x, tau, 0.025) for x, tau in nominal_points]


def test_default_integrator_per_step_error_below_1e6_rad(model, nominal_points, references) -> None:
    proc = BipedProcess(model)  # defaults: dt = 0.025 s, DP5, 2 substeps
    assert proc.dt == 0.025 and proc.integrator == "dp5" and proc.substeps == 2
    err_q = [np.abs(proc(x, tau)[:6] - ref[:6]).max() for (x, tau), ref in zip(nominal_points, references)]
    err_v = [np.abs(proc(x, tau)[6:] - ref[6:]).max() for (x, tau), ref in zip(nominal_points, references)]
    assert max(err_q) < 1e-6, err_q       # the accuracy bar (rad); measured max ~2e-7 at 2 rad/s
    assert max(err_q[:4]) < 1e-8, err_q   # rates <= 0.5 rad/s: ~1e-9
    assert max(err_v) < 1e-4, err_v       # rad/s


def test_rk4_with_two_substeps_misses_the_bar_at_gait_rates(model, nominal_points, references) -> None:
    """Why the default is not RK4 x 2 (same cost class): it fails at 1-2 rad/s."""
    proc = BipedProcess(model, integrator="rk4", substeps=2)
    err = [np.abs(proc(x, tau)[:6] - ref[:6]).max() for (x, tau), ref in zip(nominal_points, references)]
    assert max(err[:3]) < 1e-6 and max(err) > 1e-6, err


@pytest.mark.parametrize("integrator", ["rk4", "dp5", "rk2", "rk6", "tsit5"])
def test_convergence_order(model, nominal_points, references, integrator) -> None:
    """Over one sample, halving the step divides the error by about 2^order."""
    x, tau = nominal_points[4]
    ref = references[4]
    order = TABLEAUS[integrator].order
    e1 = np.abs(BipedProcess(model, substeps=4, integrator=integrator)(x, tau) - ref).max()
    e2 = np.abs(BipedProcess(model, substeps=8, integrator=integrator)(x, tau) - ref).max()
    assert 0.6 * 2 ** order < e1 / e2 < 1.5 * 2 ** order, (integrator, e1, e2)


def _order_conditions(a: np.ndarray, b: np.ndarray) -> list[tuple[int, float, float]]:
    """Butcher's order conditions up to order 5, (order, sum, its closed form), for an explicit tableau
    with c_i = sum_j a_ij (the 1, 1, 2, 4 and 9 rooted trees of orders 1 to 5)."""
    c = a.sum(axis=1)
    Ac, Ac2, Ac3 = a @ c, a @ c ** 2, a @ c ** 3
    AAc = a @ Ac
    return [(1, b.sum(), 1), (2, b @ c, 1 / 2), (3, b @ c ** 2, 1 / 3), (3, b @ Ac, 1 / 6),
            (4, b @ c ** 3, 1 / 4), (4, b @ (c * Ac), 1 / 8), (4, b @ Ac2, 1 / 12), (4, b @ AAc, 1 / 24),
            (5, b @ c ** 4, 1 / 5), (5, b @ (c ** 2 * Ac), 1 / 10), (5, b @ Ac ** 2, 1 / 20),
            (5, b @ (c * Ac2), 1 / 15), (5, b @ Ac3, 1 / 20), (5, b @ (c * AAc), 1 / 30),
            (5, b @ (a @ (c * Ac)), 1 / 40), (5, b @ (a @ Ac2), 1 / 60), (5, b @ (a @ AAc), 1 / 120)]


@pytest.mark.parametrize("name", sorted(TABLEAUS))
def test_every_tableau_satisfies_the_order_conditions_of_its_order(name) -> None:
    tab = TABLEAUS[name]
    conditions = _order_conditions(tab.a, tab.b)
    for order, value, exact in conditions:
        if order <= tab.order:
            assert value == pytest.approx(exact, rel=1e-13, abs=1e-14), (name, order, value, exact)
    if tab.order < 5:  # and fails one of the next order (the order given is the order it has)
        assert any(abs(v - e) > 1e-6 for o, v, e in conditions if o == tab.order + 1), name


def test_dp5_tableau_is_dormand_prince() -> None:
    tab = TABLEAUS["dp5"]
    np.testing.assert_allclose(tab.a[:, :5], RK45.A[:6, :5], rtol=1e-15)
    np.testing.assert_allclose(tab.b, RK45.B, rtol=1e-15)
    for t in TABLEAUS.values():
        assert np.allclose(np.triu(t.a), 0) and t.b.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("integrator, substeps", [("dp5", 2), ("rk4", 1)])
def test_analytic_jacobian_matches_finite_differences(model, nominal_points, integrator, substeps) -> None:
    proc = BipedProcess(model, integrator=integrator, substeps=substeps)
    for x, tau in nominal_points[::3]:
        Fx, Fu = proc.jacobian(x, tau)
        Gx, Gu = proc.fd_jacobian(x, tau)
        assert Fx.shape == (12, 12) and Fu.shape == (12, 6)
        np.testing.assert_allclose(Fx, Gx, rtol=0, atol=1e-7 * np.abs(Fx).max())
        np.testing.assert_allclose(Fu, Gu, rtol=0, atol=1e-7 * np.abs(Fu).max())
        np.testing.assert_array_equal(proc.state_jacobian(x, tau), Fx)


@pytest.mark.parametrize("backend", ["pool", "loop"])
def test_batched_equals_per_state(model, nominal_points, backend) -> None:
    if backend == "pool" and not hasattr(pin, "abaInParallel"):
        pytest.skip("this Pinocchio has no abaInParallel")
    proc = BipedProcess(model, aba_backend=backend)
    X = np.array([x for x, _ in nominal_points])
    U = np.array([tau for _, tau in nominal_points])
    batched = proc(X, U)
    single = np.array([proc(x, u) for x, u in zip(X, U)])
    np.testing.assert_allclose(batched, single, rtol=0, atol=1e-13)
    # one torque for the whole batch == that torque repeated
    np.testing.assert_allclose(proc(X, U[0]), proc(X, np.tile(U[0], (len(X), 1))), rtol=0, atol=1e-13)
    assert proc(X[0], U[0]).shape == (12,)


def test_backends_agree(model, nominal_points) -> None:
    if not hasattr(pin, "abaInParallel"):
        pytest.skip("this Pinocchio has no abaInParallel")
    X = np.array([x for x, _ in nominal_points])
    U = np.array([tau for _, tau in nominal_points])
    a = BipedProcess(model, aba_backend="pool")(X, U)
    b = BipedProcess(model, aba_backend="loop")(X, U)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_continuous_dynamics_is_aba(model, nominal_points) -> None:
    proc = BipedProcess(model)
    data = model.createData()
    x, tau = nominal_points[5]
    xd = proc.continuous(x, tau)
    np.testing.assert_allclose(xd[:6], x[6:])
    np.testing.assert_allclose(xd[6:], pin.aba(model, data, x[:6], x[6:], tau), atol=1e-12)


def test_process_model_bad_input(model) -> None:
    with pytest.raises(ParameterError):
        BipedProcess(model, dt=0.0)
    with pytest.raises(ParameterError):
        BipedProcess(model, substeps=0)
    with pytest.raises(ParameterError):
        BipedProcess(model, integrator="rk45")
    with pytest.raises(ParameterError):
        BipedProcess(model, aba_backend="gpu")
    with pytest.raises(ParameterError):
        BipedProcess("not a model")  # type: ignore[arg-type]
    proc = BipedProcess(model)
    x = np.zeros(12)
    with pytest.raises(ParameterError, match="torque"):
        proc(x, None)
    with pytest.raises(ShapeError):
        proc(x, np.zeros(5))
    with pytest.raises(ShapeError):
        proc(np.zeros((3, 11)), np.zeros(6))
    with pytest.raises(ShapeError):
        proc(np.zeros((3, 12)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="NaN"):
        proc(x, np.full(6, np.nan))


def test_measurement_model() -> None:
    rng = np.random.default_rng(1)
    X = rng.standard_normal((5, 12))
    full = MeasurementModel()
    np.testing.assert_array_equal(full(X), X)
    angles = MeasurementModel(range(6))
    np.testing.assert_array_equal(angles(X), X[:, :6])
    assert angles.dim_z == 6 and angles.jacobian().shape == (6, 12)
    C = rng.standard_normal((3, 12))
    lin = MeasurementModel(C)
    np.testing.assert_allclose(lin(X), X @ C.T)
    np.testing.assert_allclose(lin(X[0]), C @ X[0])
    with pytest.raises(ParameterError):
        MeasurementModel([0, 12])
    with pytest.raises(ShapeError):
        MeasurementModel(np.ones((2, 11)))
    with pytest.raises(ShapeError):
        full(np.ones((2, 11)))
