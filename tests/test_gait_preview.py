"""The ZMP preview-control walk (t2biped.gaits.preview) against independent oracles."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.errors import ParameterError
from t2biped.gaits.paper_step import planar_fk
from t2biped.gaits.preview import PreviewGaitParams, cart_table_zmp, plan_preview_walk, preview_gains, preview_track
from t2biped.robot.model import stance_model, total_com
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.robot.zmp import zmp

G = 9.81


@pytest.fixture(scope="module")
def plan():
    return plan_preview_walk(PreviewGaitParams(steps=3))


def test_preview_servo_tracks_a_step_reference():
    # A 0.1 m step of the ZMP reference at t = 2 s. The cart-table's ZMP is
    # recomputed from the returned state in closed form, p = c - zc cdd / g,
    # and must settle on the reference; the CoM ends at rest over it.
    dt, zc = 0.005, 0.26
    t = np.arange(0, 5.0, dt)
    ref = np.where(t < 2.0, 0.0, 0.1)
    states, z = preview_track(ref, dt, zc, G)
    p = cart_table_zmp(states[:, 0], states[:, 2], zc, G)
    np.testing.assert_allclose(p, z, atol=1e-15)
    after = t > 2.6
    assert np.max(np.abs(p[after] - ref[after])) < 1e-3
    assert np.max(np.abs(p[t < 1.0] - ref[t < 1.0])) < 1e-3
    assert abs(states[-1, 0] - 0.1) < 1e-4 and abs(states[-1, 1]) < 1e-4
    # preview: the CoM starts moving before the step (anticipation)
    assert states[np.searchsorted(t, 1.9), 0] > 0.005


def test_preview_gains_decay():
    gi, gx, gd = preview_gains(0.005, 0.26, G, 1.0, 1e-6, 320)
    assert gi > 0 and gd.shape == (320,)
    # the preview gains decay: far-future references matter less
    assert abs(gd[-1]) < 1e-3 * abs(gd[0])
    assert np.isfinite(gx).all() and np.all(gd < 0)


def test_multibody_zmp_stays_near_the_reference(plan):
    # Pinocchio's centroidal ZMP of the planned (q, qd, qdd), independent of the cart-table model.
    model = stance_model()
    data = model.createData()
    err = np.array([zmp(model, data, plan.q[k], plan.qd[k], plan.qdd[k])[0] + plan.base[k, 0] - plan.zmp_ref[k]
                    for k in range(len(plan))])
    assert np.max(np.abs(err)) < 0.008


def test_multibody_com_is_the_cart_and_height_constant(plan):
    model = stance_model()
    data = model.createData()
    for k in range(0, len(plan), 7):
        _, c = total_com(model, data, plan.q[k])
        assert abs(c[0] + plan.base[k, 0] - plan.com[k, 0]) < 1e-9
        assert abs(c[2] - 0.26) < 1e-9


def test_ik_round_trip_by_forward_kinematics(plan):
    fk = planar_fk(plan.q)
    np.testing.assert_allclose(fk["hip"] + np.stack([plan.base[:, 0], 0 * plan.base[:, 0]], 1),
                               plan.trunk[:, :2], atol=1e-12)
    np.testing.assert_allclose(fk["swing_ankle"][:, 0] + plan.base[:, 0], plan.ankles[:, 1, 0], atol=1e-12)
    np.testing.assert_allclose(fk["swing_ankle"][:, 1], plan.ankles[:, 1, 1], atol=1e-12)
    np.testing.assert_allclose(fk["trunk_pitch"], 0.0, atol=1e-12)
    np.testing.assert_allclose(fk["swing_foot_pitch"], 0.0, atol=1e-12)


def test_feet_flat_on_the_floor_when_planned_in_contact(plan):
    model = stance_model()
    data = model.createData()
    h = DEFAULT_PARAMS.ankle_height
    for k in np.flatnonzero(plan.contacts[:, 1]):
        pin.framesForwardKinematics(model, data, plan.q[k])
        for name in ("swing_heel", "swing_toe"):
            assert abs(data.oMf[model.getFrameId(name)].translation[2]) < 1e-12
        pin.forwardKinematics(model, data, plan.q[k], plan.qd[k])
        vel = pin.getFrameVelocity(model, data, model.getFrameId("swing_heel"), pin.LOCAL_WORLD_ALIGNED)
        assert np.max(np.abs(vel.vector)) < 1e-9
    # swing sole strictly above the floor in single support away from lift-off/touch-down
    ss = plan.phase == "single"
    assert np.all(plan.ankles[ss, 1, 1] >= h - 1e-12)
    assert np.max(plan.ankles[ss, 1, 1]) == pytest.approx(h + 0.02, abs=1e-3)


def test_plan_is_continuous_and_exchanges_are_mirror_images(plan):
    from t2biped.dynamics.exchange import mirror_q

    # At the exchange the new labels are the mirror image of the old ones
    # (both feet flat), one sample later.
    for k in np.flatnonzero(plan.exchange):
        T = plan.gait.sample_time
        np.testing.assert_allclose(plan.q[k], mirror_q(plan.q[k - 1]) + T * mirror_q(plan.qd[k - 1]), atol=5e-3)
    # Sampled on the 5 ms planning grid, positions, rates and accelerations are
    # consistent (trapezoid rule, error O(T^3) times the next derivative).
    fine = plan_preview_walk(PreviewGaitParams(steps=3, sample_time=0.005))
    T = 0.005
    keep = ~fine.exchange[1:]
    dq = (fine.q[1:] - fine.q[:-1]) - T * (fine.qd[1:] + fine.qd[:-1]) / 2
    dv = (fine.qd[1:] - fine.qd[:-1]) - T * (fine.qdd[1:] + fine.qdd[:-1]) / 2
    assert np.abs(dq[keep]).max() < 2e-5
    assert np.abs(dv[keep]).max() < 3e-4
    # no jump in the accelerations either
    assert np.abs(np.diff(fine.qdd, axis=0)[keep]).max() < 3.0
    np.testing.assert_allclose(plan.qd[0], 0.0, atol=1e-3)
    np.testing.assert_allclose(plan.qd[-1], 0.0, atol=1e-3)


def test_phases_support_polygon_and_steps(plan):
    g = plan.gait
    assert len(plan.touchdowns) == g.steps
    assert plan.exchange.sum() == g.steps - 1
    ss = plan.phase == "single"
    np.testing.assert_allclose(plan.support[ss, 1] - plan.support[ss, 0], DEFAULT_PARAMS.sole_length)
    ds = plan.phase == "double"
    np.testing.assert_allclose(plan.support[ds, 1] - plan.support[ds, 0], DEFAULT_PARAMS.sole_length + g.step_length)
    assert np.all((plan.zmp_ref >= plan.support[:, 0]) & (plan.zmp_ref <= plan.support[:, 1]))
    assert set(plan.step_index) == {-1, 0, 1, 2}
    assert np.all((plan.load_share >= 0) & (plan.load_share <= 1))
    assert np.all(plan.load_share[ss] == 0)


def test_bad_parameters_are_named():
    with pytest.raises(ParameterError, match="step_length"):
        PreviewGaitParams(step_length=-0.1)
    with pytest.raises(ParameterError, match="double_support"):
        PreviewGaitParams(double_support=0.013)
    with pytest.raises(ParameterError, match="steps"):
        PreviewGaitParams(steps=0)


@pytest.mark.parametrize("profile", ["sextic", "liftoff"])
def test_lift_shapes_land_at_rest_and_their_derivatives_are_right(profile):
    from t2biped.gaits.preview import lift_shape

    t = np.linspace(0.0, 1.0, 2001)
    b, bd, bdd = lift_shape(t, profile)
    assert b.max() == pytest.approx(1.0, abs=1e-6) and b[0] == 0 and abs(b[-1]) < 1e-15
    assert bd[0] == 0 and abs(bd[-1]) < 1e-12 and abs(bdd[-1]) < 1e-12   # lands at zero velocity and acceleration
    h = 1e-6
    inner = t[1:-1]
    fd = (lift_shape(inner + h, profile)[0] - lift_shape(inner - h, profile)[0]) / (2 * h)
    np.testing.assert_allclose(fd, bd[1:-1], atol=1e-6)
    fd2 = (lift_shape(inner + h, profile)[1] - lift_shape(inner - h, profile)[1]) / (2 * h)
    np.testing.assert_allclose(fd2, bdd[1:-1], atol=1e-5)
    assert (bdd[0] == 0) == (profile == "sextic")
