"""The loop's closed-form planar FK (:mod:`t2biped.loop.batch_kinematics`) against Pinocchio's
``forwardKinematics`` + ``updateFramePlacement``, state by state: bit for bit, at every batch size."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.loop.batch_kinematics import PlanarChain
from t2biped.robot.model import floating_model, stance_model
from t2biped.robot.params import BipedParams
from t2biped.robot.zmp import PlanarWrench, ground_point, ground_points, ground_wrench

FRAMES = ("stance_hip", "swing_ankle", "swing_heel", "swing_toe", "stance_heel", "stance_toe", "trunk",
          "stance_knee")


@pytest.mark.parametrize("params", [BipedParams(), BipedParams(thigh_length=0.151, shank_length=0.117)])
def test_positions_equal_pinocchio_bit_for_bit(params: BipedParams) -> None:
    model = stance_model(params)
    data = model.createData()
    ids = [model.getFrameId(name) for name in FRAMES]
    chain = PlanarChain.of(model, ids)
    assert chain is not None
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 7, 16, 33, 250):
        Q = rng.uniform(-2.5, 2.5, (n, model.nq))
        x, z = chain.positions(Q)
        assert x.shape == z.shape == (n, len(ids))
        for i in range(n):
            pin.forwardKinematics(model, data, Q[i])
            for k, fid in enumerate(ids):
                pin.updateFramePlacement(model, data, fid)
                assert x[i, k] == data.oMf[fid].translation[0] and z[i, k] == data.oMf[fid].translation[2], \
                    (n, i, FRAMES[k])


def test_a_state_alone_equals_it_in_a_batch() -> None:
    model = stance_model()
    chain = PlanarChain.of(model, [model.getFrameId("swing_toe"), model.getFrameId("stance_hip")])
    Q = np.random.default_rng(1).uniform(-1, 1, (37, 6))
    x, z = chain.positions(Q)
    for i in (0, 17, 36):
        xi, zi = chain.positions(Q[i:i + 1])
        assert np.array_equal(xi[0], x[i]) and np.array_equal(zi[0], z[i])


def test_a_model_the_closed_form_does_not_fit_gets_none() -> None:
    model = stance_model()
    tilted = pin.Model(model)
    tilted.jointPlacements[3] = pin.SE3(pin.utils.rotate("y", 0.1), tilted.jointPlacements[3].translation)
    assert PlanarChain.of(tilted, [tilted.getFrameId("swing_toe")]) is None
    floating = floating_model()  # a sagittal floating base: not a revolute-y chain
    assert PlanarChain.of(floating, [floating.getFrameId("r_toe")]) is None


@pytest.mark.parametrize("params", [BipedParams(), BipedParams(thigh_length=0.151, shank_length=0.117)])
def test_planar_wrench_equals_pinocchio_centroidal_wrench(params: BipedParams) -> None:
    """The closed-form ground wrench against the centroidal momentum rate of Pinocchio
    (:func:`ground_wrench`), at random states, rates up to ~4 rad/s and accelerations ~100 rad/s^2:
    agreement to rounding (1e-12 relative to max(1, |value|))."""
    model = stance_model(params)
    data = model.createData()
    wrench = PlanarWrench.of(model)
    assert wrench is not None
    rng = np.random.default_rng(11)
    Q, V, A = rng.uniform(-2, 2, (200, 6)), 2 * rng.standard_normal((200, 6)), 50 * rng.standard_normal((200, 6))
    F, M = wrench.wrench(Q, V, A)
    for i in range(200):
        f, m = ground_wrench(model, data, Q[i], V[i], A[i])
        np.testing.assert_allclose(F[i], f, rtol=1e-12, atol=1e-12 * max(1.0, abs(f).max()))
        np.testing.assert_allclose(M[i], m, rtol=1e-12, atol=1e-12 * max(1.0, abs(m).max()))
    points, valid = ground_points(F, M)
    for i in range(200):
        want = ground_point(*ground_wrench(model, data, Q[i], V[i], A[i]))
        assert valid[i] == (want is not None)
        if want is not None:
            np.testing.assert_allclose(points[i], want, rtol=1e-11, atol=1e-12)
        else:
            assert np.isnan(points[i]).all()
    assert 0 < valid.sum() < 200  # both branches met


def test_planar_wrench_of_a_tilted_inertia_is_none() -> None:
    model = pin.Model(stance_model())
    inertia = model.inertias[3]
    I = inertia.inertia.copy()
    I[0, 1] = I[1, 0] = 1e-4
    model.inertias[3] = pin.Inertia(inertia.mass, inertia.lever, I)
    assert PlanarWrench.of(model) is None
