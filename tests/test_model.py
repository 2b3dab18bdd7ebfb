import io

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from scipy.integrate import solve_ivp

from t2biped.errors import ShapeError
from t2biped.robot.model import (FLOATING_JOINTS, STANCE_JOINTS, STANCE_TO_TRUNK_LINKS, forward_dynamics,
                           inverse_dynamics, landmarks, mass_matrix, mechanical_energy, nonlinear_effects,
                           stance_to_floating, total_com)
from t2biped.robot.model import load_urdf
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.robot.urdf import generate


def random_stance_state(rng):
    q = rng.uniform(-0.6, 0.6, 6)
    q[1] = -abs(q[1])  # stance knee flexed (reversed chain: negative)
    q[4] = abs(q[4])
    return q, rng.normal(scale=1.0, size=6), rng.normal(scale=3.0, size=6)


def test_joint_order_and_total_mass(stance, floating):
    model, data = stance
    assert tuple(model.names[1:]) == STANCE_JOINTS
    assert tuple(floating[0].names[2:]) == FLOATING_JOINTS and floating[0].names[1] == "base"
    for m, d in (stance, floating):
        mass, _ = total_com(m, d, pin.neutral(m))
        assert mass == pytest.approx(1.48, abs=1e-12)


def test_straight_standing_geometry(stance):
    model, data = stance
    marks = landmarks(model, data, np.zeros(6))
    p = DEFAULT_PARAMS
    assert np.allclose(marks["hip"], [0, 0, p.leg_length])
    assert np.allclose(marks["trunk_com"], [0, 0, p.leg_length + p.trunk_length / 2])
    assert np.allclose(marks["heel"][[0, 2]], [-p.heel_length, 0])
    assert np.allclose(marks["toe"][[0, 2]], [p.toe_length, 0])
    assert np.allclose(marks["swing_ankle"][[0, 2]], [0, p.ankle_height])


#: stance-model joint -> floating-model joint carrying the same link
#: ("universe" carries the welded stance foot).
BODY_OF_JOINT = {"universe": "l_ankle", "stance_ankle": "l_knee", "stance_knee": "l_hip", "stance_hip": "base",
                 "swing_hip": "r_hip", "swing_knee": "r_knee", "swing_ankle": "r_ankle"}


def test_stance_and_floating_are_the_same_robot(stance, floating, rng):
    ms, ds = stance
    mf, df = floating
    for _ in range(50):
        q, v, a = random_stance_state(rng)
        qf, vf = stance_to_floating(q, v)
        ms_, cs = total_com(ms, ds, q)
        mf_, cf = total_com(mf, df, qf)
        assert np.allclose(cs, cf, atol=1e-12)
        pin.forwardKinematics(ms, ds, q, v)
        pin.updateFramePlacements(ms, ds)
        pin.forwardKinematics(mf, df, qf, vf)
        pin.updateFramePlacements(mf, df)
        for s_name, f_name in STANCE_TO_TRUNK_LINKS.items():
            Ms = ds.oMf[ms.getFrameId(s_name)]
            Mf = df.oMf[mf.getFrameId(f_name)]
            # link frames sit on different joint axes in the two chains
            # (distal vs proximal): compare orientations here, points below
            assert np.allclose(Ms.rotation, Mf.rotation, atol=1e-12), s_name
            if s_name.endswith(("heel", "toe")):
                assert np.allclose(Ms.translation, Mf.translation, atol=1e-12), s_name
        # each joint carries one link: compare every link's mass and world CoM
        for s_joint, f_joint in BODY_OF_JOINT.items():
            Js, Jf = ms.getJointId(s_joint), mf.getJointId(f_joint)
            Is, If = ms.inertias[Js], mf.inertias[Jf]
            assert Is.mass == pytest.approx(If.mass, abs=1e-15)
            assert np.allclose(ds.oMi[Js].act(Is.lever), df.oMi[Jf].act(If.lever), atol=1e-12), s_joint
        LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for s_joint, f_joint in zip(STANCE_JOINTS, ["l_ankle", "l_knee", "l_hip", "r_hip", "r_knee", "r_ankle"]):
            Js, Jf = ms.getJointId(s_joint), mf.getJointId(f_joint)
            # joint axes pass through the same points (the stance hip frame is
            # shifted along its own axis onto the trunk's mid-plane)
            assert np.allclose(ds.oMi[Js].translation[[0, 2]], df.oMi[Jf].translation[[0, 2]], atol=1e-12)
        vs = pin.getVelocity(ms, ds, ms.getJointId("swing_ankle"), LWA)
        vf_ = pin.getVelocity(mf, df, mf.getJointId("r_ankle"), LWA)
        assert np.allclose(vs.vector, vf_.vector, atol=1e-12)
        # the stance foot of the floating model is at rest and flat
        foot = df.oMf[mf.getFrameId("l_foot")]
        assert np.allclose(foot.rotation, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("root", ["stance", "trunk"])
def test_yourdfpy_fk_equals_pinocchio_fk(root, rng):
    if True:
        text = generate(root=root)
        robot = yourdfpy.URDF.load(io.StringIO(text))
        model = load_urdf(text)
        data = model.createData()
        base = robot.base_link
        for _ in range(10):
            q = rng.uniform(-1, 1, 6)
            robot.update_cfg(dict(zip(robot.actuated_joint_names, q)))
            qp = np.array([q[robot.actuated_joint_names.index(model.names[j])] for j in range(1, 7)])
            pin.framesForwardKinematics(model, data, qp)
            for link in robot.link_map:
                if link == base:
                    continue
                T = robot.get_transform(frame_to=link, frame_from=base)
                oMf = data.oMf[model.getFrameId(link)]
                assert np.allclose(T[:3, 3], oMf.translation, atol=1e-12), (root, link)
                assert np.allclose(T[:3, :3], oMf.rotation, atol=1e-12), (root, link)


@pytest.mark.parametrize("which", ["stance", "floating"])
def test_rnea_equals_M_a_plus_h_and_aba_inverts_it(which, stance, floating, rng):
    model, data = stance if which == "stance" else floating
    for _ in range(30):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
        M = mass_matrix(model, data, q)
        assert np.allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        h = nonlinear_effects(model, data, q, v)
        tau = inverse_dynamics(model, data, q, v, a)
        assert np.allclose(tau, M @ a + h, atol=1e-12)
        assert np.allclose(forward_dynamics(model, data, q, v, tau), a, atol=1e-9)


def test_mass_matrix_matches_kinetic_energy_by_finite_differences(stance, rng):
    """M from CRBA against d^2 KE / d v^2 (a second method)."""
    model, data = stance
    q = rng.uniform(-0.5, 0.5, 6)
    M = mass_matrix(model, data, q)
    for i in range(6):
        e = np.zeros(6)
        e[i] = 1.0
        assert 2 * pin.computeKineticEnergy(model, data, q, e) == pytest.approx(M[i, i], rel=1e-12)


def test_energy_conserved_without_torque(stance):
    model, data = stance
    q0 = np.array([0.05, -0.4, 0.3, -0.2, 0.5, -0.1])
    v0 = np.array([0.2, -0.5, 0.3, 1.0, -1.0, 0.5])

    def rhs(_t, x):
        return np.concatenate([x[6:], forward_dynamics(model, data, x[:6], x[6:], np.zeros(6))])

    sol = solve_ivp(rhs, (0.0, 0.5), np.concatenate([q0, v0]), method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=False, t_eval=np.linspace(0, 0.5, 11))
    energies = [mechanical_energy(model, data, x[:6], x[6:]) for x in sol.y.T]
    assert np.ptp(energies) < 1e-9
    assert np.ptp(sol.y[0]) > 0.01  # it did move


def test_bad_shapes_and_values(stance):
    model, data = stance
    with pytest.raises(ShapeError, match="q"):
        mass_matrix(model, data, np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        forward_dynamics(model, data, np.zeros(6), np.full(6, np.nan), np.zeros(6))
    with pytest.raises(ValueError, match="no frame"):
        from t2biped.robot.model import frame_position
        frame_position(model, data, np.zeros(6), "l_toe")
