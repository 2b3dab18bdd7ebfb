"""MuJoCo contact plant and its MJCF, against independent truth (Pinocchio, the plan)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from t2biped.control.joint import computed_torque, feedforward_torques
from t2biped.errors import ParameterError, ShapeError
from t2biped.gaits.paper_step import plan_at, plan_step
from t2biped.plants.mujoco import FallCriterion, MujocoPlant
from t2biped.robot.mjcf import MJCF_FILE, ContactParams, generate_mjcf
from t2biped.robot.model import STANCE_JOINTS, total_com
from t2biped.robot.params import BipedParams
from t2biped.robot.zmp import ground_wrench, zmp

REPO = Path(__file__).resolve().parents[1]
LINKS = ("stance_foot", "stance_shank", "stance_thigh", "trunk", "swing_thigh", "swing_shank", "swing_foot")


@pytest.fixture(scope="module")
def plan():
    return plan_step()


@pytest.fixture(scope="module")
def ff(plan, stance):
    return feedforward_torques(stance[0], plan.q, plan.qd, plan.qdd)


def _x(q, v=None):
    return np.concatenate([q, np.zeros(6) if v is None else v])[None]


def test_committed_mjcf_equals_generator():
    committed = (REPO / "urdf" / MJCF_FILE).read_text()
    assert committed == generate_mjcf(), "run `t2biped urdf` to regenerate urdf/"


def test_mjcf_structure_mass_com_and_frames_match_stance_model(stance, rng):
    model, data = stance
    m = mujoco.MjModel.from_xml_string(generate_mjcf())
    d = mujoco.MjData(m)
    names = [m.joint(j).name for j in range(m.njnt)]
    assert names == ["base_x", "base_z", "base_pitch", *STANCE_JOINTS]
    assert not m.jnt_limited.any() and not m.actuator_ctrllimited.any()
    assert np.all(m.actuator_gear[:, 0] == 1) and list(m.actuator_trnid[:, 0]) == list(range(3, 9))
    assert np.isclose(m.body_subtreemass[0], total_com(model, data, np.zeros(6))[0], rtol=1e-14)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 6)
        d.qpos[:] = np.r_[0.0, 0.0, 0.0, q]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mass, com = total_com(model, data, q)
        assert np.allclose(d.subtree_com[0], com, atol=1e-14)
        pin.framesForwardKinematics(model, data, q)
        for name in LINKS:
            placement = data.oMf[model.getFrameId(name)]
            assert np.allclose(d.xpos[m.body(name).id], placement.translation, atol=1e-14), name
            assert np.allclose(d.xmat[m.body(name).id].reshape(3, 3), placement.rotation, atol=1e-14), name
    # The base coordinates are the stance sole frame's pose.
    d.qpos[:3] = (0.3, -0.02, 0.4)
    mujoco.mj_kinematics(m, d)
    site = m.site("stance_sole_frame").id
    R = d.site_xmat[site].reshape(3, 3)
    assert np.allclose([d.site_xpos[site][0], d.site_xpos[site][2], np.arctan2(R[0, 2], R[0, 0])],
                       d.qpos[:3], atol=1e-14)
    # Only the two soles can touch anything, and only the ground.
    soles = {m.geom("stance_sole").id, m.geom("swing_sole").id}
    ground = m.geom("ground").id
    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            bits = (m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])
            assert bool(bits) == ({a, b} & soles != set() and ground in (a, b)), (a, b)


def test_locked_foot_qacc_equals_aba(stance, rng):
    model, data = stance
    m = mujoco.MjModel.from_xml_string(generate_mjcf(fixed_base=True))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # random states put the swing foot underground
    d = mujoco.MjData(m)
    assert m.nv == 6
    worst = 0.0
    for _ in range(20):
        q, v, tau = rng.uniform(-1.5, 1.5, 6), rng.uniform(-3.0, 3.0, 6), rng.uniform(-2.0, 2.0, 6)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, tau
        mujoco.mj_forward(m, d)
        a = pin.aba(model, data, q, v, tau)
        worst = max(worst, np.linalg.norm(d.qacc - a) / np.linalg.norm(a))
    assert worst < 1e-10


def test_contact_cop_equals_pinocchio_zmp_within_a_hold(stance, plan, ff):
    """Open loop with the plan's torques, substep by substep: once the contact has
    settled (5 ms into each hold), the CoP of the contact forces is the ZMP of
    the joint state and MuJoCo's joint accelerations, and the foot stays flat."""
    model, data = stance
    k0 = 8  # swing foot clear of the ground
    plant = MujocoPlant()
    plant.reset(_x(plan.q[k0], plan.qd[k0]))
    m, d = plant.model, plant.datas[0]
    settle = round(0.005 / plant.contact.timestep)
    errors, start = [], []
    plant.step(ff[k0][None])  # run-in: the contact loads from rest at reset
    for k in range(k0 + 1, k0 + 4):
        d.ctrl[:] = ff[k]
        for j in range(plant.nstep):
            mujoco.mj_forward(m, d)
            force, _ = plant._contacts(d, 0)
            x = plant.x[0]
            p = zmp(model, data, x[:6], x[6:], d.qacc[3:9])
            if j >= settle:
                errors.append(plant.stance_contact.cop[0, 0] - p[0])
                f_pin, _ = ground_wrench(model, data, x[:6], x[6:], d.qacc[3:9])
                assert np.allclose(force[[0, 2]], f_pin[[0, 2]], atol=0.05)  # 0.3 % of the weight
            elif j == 0:
                start.append(plant.stance_contact.cop[0, 0] - p[0])
            assert plant.stance_contact.heel[0] and plant.stance_contact.toe[0]
            assert not np.any(plant.swing_contact.heel | plant.swing_contact.toe)
            mujoco.mj_step(m, d)
        assert abs(plant.foot_pose[0, 2]) < 1e-4
    assert np.max(np.abs(errors)) < 1e-4
    # At the torque switch the soft contact lags: a few mm, documented, not more.
    assert np.max(np.abs(start)) < 5e-3


def test_step_reports_start_of_hold_quantities(stance, plan, ff):
    model, data = stance
    k0 = 8
    plant = MujocoPlant(n_runs=1)
    plant.reset(_x(plan.q[k0], plan.qd[k0]))
    for k in range(k0, k0 + 4):
        x = plant.x
        out = plant.step(ff[k][None])
        p = zmp(model, data, x[0, :6], x[0, 6:], out.acceleration[0])
        if k > k0:  # at reset the contact is not yet loaded
            assert abs(out.cop[0, 0] - p[0]) < 5e-3  # the switch transient (module docstring)
        assert np.isclose(out.ground_force[0, 2], 1.48 * 9.81, rtol=0.05)
        assert np.all(np.abs(out.foot_pose[0]) < 1e-4)
        assert out.heel_contact[0] and out.toe_contact[0] and not out.fallen[0]
        assert np.isnan(out.fall_offset[0])
        assert np.array_equal(out.x, plant.x)


def test_zmp_beyond_the_toe_tips_the_foot(stance):
    model, data = stance
    q = plan_at(0.5).q[0]
    tau = pin.rnea(model, data, q, np.zeros(6), np.zeros(6))
    tau[0] -= 2.0  # the ankle pushes the toe down
    assert zmp(model, data, q, np.zeros(6), pin.aba(model, data, q, np.zeros(6), tau))[0] > 0.07
    plant = MujocoPlant()
    plant.reset(_x(q))
    pitch, heel, fallen = [], [], []
    for _ in range(8):
        out = plant.step(tau[None])
        pitch.append(out.foot_pose[0, 2])
        heel.append(out.heel_contact[0])
        fallen.append(out.fallen[0])
        if out.fallen[0]:
            assert out.fall_offset[0] == plant.dt
            break
    assert fallen[-1] and pitch[1] > pitch[0] >= -1e-6
    assert not all(heel)


def test_standing_lean_held_by_computed_torque(stance):
    model, data = stance
    q_d = plan_at(0.5).q[0]
    plant = MujocoPlant()
    lean = np.array([0.03, 0, 0, 0, 0, 0])
    plant.reset(_x(q_d + lean))
    for _ in range(40):
        x = plant.x[0]
        tau = computed_torque(model, data, x[:6], x[6:], q_d, np.zeros(6), np.zeros(6))
        out = plant.step(tau[None])
        assert out.heel_contact[0] and out.toe_contact[0] and not out.fallen[0]
        assert abs(out.foot_pose[0, 2]) < 1e-3
    assert np.allclose(plant.x[0], np.r_[q_d, np.zeros(6)], atol=2e-3)
    assert np.max(np.abs(plant.x[0] - np.r_[q_d, np.zeros(6)])) < 0.1 * 0.03


def test_substep_independence(plan, ff):
    """Euler converges at first order: halving the substep halves the change."""
    k0 = 8
    finals = {}
    for ts in (0.0005, 0.00025, 0.000125):
        plant = MujocoPlant(contact=ContactParams(timestep=ts))
        plant.reset(_x(plan.q[k0], plan.qd[k0]))
        for k in range(k0, k0 + 3):
            plant.step(ff[k][None])
        finals[ts] = plant.x[0]
    d1 = np.abs(finals[0.0005] - finals[0.00025])
    d2 = np.abs(finals[0.00025] - finals[0.000125])
    assert d1[:6].max() < 3e-4 and d1[6:].max() < 5e-3
    assert d2.max() < 0.6 * d1.max()


def test_batch_runs_are_deterministic_and_inactive_runs_untouched(plan, ff):
    k0 = 8
    x0 = np.repeat(_x(plan.q[k0], plan.qd[k0]), 3, axis=0)
    batch, single = MujocoPlant(n_runs=3), MujocoPlant(n_runs=1)
    batch.reset(x0)
    single.reset(x0[:1])
    held = batch.x[1]
    for k in range(k0, k0 + 3):
        out = batch.step(np.repeat(ff[k][None], 3, axis=0), active=np.array([True, False, True]))
        ref = single.step(ff[k][None])
        for name in ("x", "acceleration", "cop", "ground_force", "foot_pose"):
            a = getattr(out, name)
            assert np.array_equal(a[0], a[2]) and np.array_equal(a[0], getattr(ref, name)[0]), name
        assert np.all(np.isnan(out.acceleration[1])) and np.all(np.isnan(out.cop[1]))
        assert not out.heel_contact[1] and not out.fallen[1]
        assert np.array_equal(batch.x[1], held)


def test_kick_reset_and_shapes(plan):
    plant = MujocoPlant(n_runs=2)
    x0 = np.repeat(_x(plan.q[8], plan.qd[8]), 2, axis=0)
    plant.reset(x0)
    assert np.array_equal(plant.x, x0)
    assert np.allclose(plant.foot_pose, [[0.0, -1e-6, 0.0]] * 2, atol=1e-15)
    assert np.array_equal(plant.base_state[:, 3:], np.zeros((2, 3)))
    dx = np.arange(24.0).reshape(2, 12) * 1e-3
    plant.kick(dx)
    assert np.allclose(plant.x, x0 + dx, atol=1e-15)
    with pytest.raises(ShapeError):
        plant.reset(x0[:1])
    with pytest.raises(ShapeError):
        plant.step(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="NaN"):
        plant.step(np.full((2, 6), np.nan))
    with pytest.raises(ValueError, match="limit"):
        plant.step(np.full((2, 6), 1e12))


@pytest.mark.parametrize("kwargs, field", [
    ({"timestep": 0.0007}, "timestep"),  # 0.025 / 0.0007 is not whole
    ({"timestep": -0.001}, "timestep"),
    ({"time_constant": 0.0009}, "time_constant"),  # < 2 x 0.5 ms
    ({"friction": -0.5}, "friction"),
    ({"damping_ratio": 0.0}, "damping_ratio"),
    ({"solimp": (0.99, 0.9, 0.001)}, "solimp"),
    ({"cone": "round"}, "cone"),
    ({"integrator": "leapfrog"}, "integrator"),
    ({"initial_depth": 0.01}, "initial_depth"),
])
def test_bad_contact_preset_names_the_field(kwargs, field):
    with pytest.raises(ParameterError, match=rf"ContactParams\.{field}"):
        MujocoPlant(contact=ContactParams(**kwargs))


def test_bad_plant_arguments():
    with pytest.raises(ParameterError, match="max_foot_pitch"):
        FallCriterion(max_foot_pitch=0.0)
    with pytest.raises(ParameterError, match="min_hip_fraction"):
        FallCriterion(min_hip_fraction=1.5)
    with pytest.raises(ParameterError, match="n_runs"):
        MujocoPlant(n_runs=0)
    with pytest.raises(ParameterError, match="params"):
        generate_mjcf(params={"trunk_mass": 1.0})


def test_params_flow_into_the_mjcf():
    m = mujoco.MjModel.from_xml_string(generate_mjcf(BipedParams(trunk_mass=2.0, toe_length=0.09)))
    assert np.isclose(m.body_mass[m.body("trunk").id], 2.0)
    assert np.isclose(m.site_pos[m.site("stance_toe").id][0], 0.09)
    size, pos = m.geom_size[m.geom("stance_sole").id], m.geom_pos[m.geom("stance_sole").id]
    assert np.isclose(pos[0] + size[0], 0.09) and np.isclose(pos[0] - size[0], -0.03)


def test_bench_plants_smoke():
    from t2biped.plants.bench import bench_plants

    rows = bench_plants(batch_sizes=(1, 2), samples=2, repeats=1, verbose=False)
    assert [r.batch for r in rows] == [1, 2]
    assert all(r.mujoco_ms > 0 and r.rigid_ms > 0 and np.isfinite(r.ratio) for r in rows)
    open_loop = bench_plants(batch_sizes=(1,), samples=2, repeats=1, mode="open_loop", verbose=False)
    assert open_loop[0].mujoco_samples == 2
    with pytest.raises(ParameterError, match="samples"):
        bench_plants(samples=0, verbose=False)
    with pytest.raises(ParameterError, match="mode"):
        bench_plants(mode="fast", verbose=False)


def test_divergence_is_a_sticky_fall(tmp_path, monkeypatch):
    """A huge torque makes MuJoCo reset the data: a fall, now and at every later step."""
    monkeypatch.chdir(tmp_path)
    plant = MujocoPlant(n_runs=2)
    plant.reset(np.zeros((2, 12)))
    tau = np.zeros((2, 6))
    tau[1, 5] = 1e6
    out = plant.step(tau)
    assert list(out.fallen) == [False, True] and list(plant.diverged) == [False, True]
    assert out.fall_offset[1] == plant.dt and plant.warnings
    again = plant.step(np.zeros((2, 6)))
    assert list(again.fallen) == [False, True] and again.fall_offset[1] == 0.0
    assert np.all(np.isnan(again.acceleration[1]))
    assert not list(tmp_path.iterdir())  # no MUJOCO_LOG.TXT


def test_a_foot_turned_through_a_whole_turn_is_a_fall_not_a_flat_foot(plan, ff):
    # A rotation by 2 pi is the identity: the sole's rotation matrix reads the foot flat, the
    # root's unwrapped base_pitch hinge says it turned (a spinning foot, seen in a tipping walk).
    k0 = 8
    plant = MujocoPlant(n_runs=2)
    plant.reset(np.repeat(_x(plan.q[k0], plan.qd[k0]), 2, axis=0))
    plant.datas[1].qpos[2] += 2 * np.pi
    out = plant.step(np.repeat(ff[k0][None], 2, axis=0))
    assert np.allclose(out.x[0], out.x[1], atol=1e-9)  # the same physical state, hold and all
    assert np.all(np.abs(out.foot_pose[:, 2]) < 1e-4)  # both read flat off the rotation
    assert not out.fallen[0]
    assert out.fallen[1] and "pitched +360" in out.fall_cause[1]
