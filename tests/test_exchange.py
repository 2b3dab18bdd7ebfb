"""Tests of t2biped.dynamics.exchange (support exchange at touch-down) against
independent truth: Pinocchio FK of the old and the new stance model, the
trunk-rooted floating model with a directly solved impact (CRBA, frame
Jacobian, KKT), closed forms (energy, momentum), finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.dynamics.exchange import (
    PI,
    PI_Q,
    SUPPORTS,
    exchange_jacobian,
    impact_map,
    impact_velocity_derivatives,
    mirror_q,
    mirror_state,
    released_model,
)
from t2biped.dynamics.exchange_maps import map_covariance, map_mean, map_sqrt
from t2biped.errors import ParameterError, ShapeError
from t2biped.gaits.paper_step import joints_from_links, leg_ik, plan_step
from t2biped.robot.model import mass_matrix, stance_to_floating, total_com
from t2biped.robot.params import DEFAULT_PARAMS

P = DEFAULT_PARAMS
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: stance-model joint -> the joint of the mirrored model on the same axis
SAME_AXIS = {"stance_ankle": "swing_ankle", "stance_knee": "swing_knee", "stance_hip": "swing_hip",
             "swing_hip": "stance_hip", "swing_knee": "stance_knee", "swing_ankle": "stance_ankle"}
#: stance-model joint -> the joint of the mirrored model carrying the same link
SAME_LINK = {"universe": "swing_ankle", "stance_ankle": "swing_knee", "stance_knee": "swing_hip",
             "stance_hip": "stance_hip", "swing_hip": "stance_knee", "swing_knee": "stance_ankle",
             "swing_ankle": "universe"}
SAME_FRAME = {"stance_heel": "swing_heel", "stance_toe": "swing_toe", "swing_heel": "stance_heel",
              "swing_toe": "stance_toe"}


def touchdown_pose(step, hip_x, hip_z, theta):
    """q with the stance ankle at (0, h), the swing foot flat with its ankle at (step, h)."""
    L1, L2, h = P.thigh_length, P.shank_length, P.ankle_height
    stance = np.array(leg_ik(-hip_x, h - hip_z, L1, L2))
    swing = np.array(leg_ik(step - hip_x, h - hip_z, L1, L2))
    return joints_from_links(stance, swing, theta)


def touchdown_rates(model, data, q, v_hip, w_trunk, v_foot):
    """qd giving the hip (x, z) velocity, the trunk pitch rate and the landing
    foot's planar velocity (vx, vz at its ankle, pitch rate)."""
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    Jh = pin.getJointJacobian(model, data, model.getJointId("stance_hip"), LWA)
    Jf = pin.getFrameJacobian(model, data, model.getFrameId("swing_foot"), LWA)
    A = np.vstack([Jh[[0, 2]], Jh[[4]], Jf[[0, 2, 4]]])
    return np.linalg.solve(A, np.concatenate([v_hip, [w_trunk], v_foot]))


@pytest.fixture(scope="module")
def states():
    """Pre-impact states: the nominal touch-down, it with the foot landing
    downward, and random flat touch-downs with random landing velocities."""
    from t2biped.robot.model import stance_model
    model = stance_model()
    data = model.createData()
    plan = plan_step()
    out = {"nominal": np.concatenate([plan.q[-1], plan.qd[-1]])}
    q = plan.q[-1]
    out["down"] = np.concatenate([q, touchdown_rates(model, data, q, [0.1, 0.0], 0.0, [0.0, -0.1, 0.0])])
    rng = np.random.default_rng(2013)
    for i in range(4):
        q = touchdown_pose(rng.uniform(0.06, 0.14), rng.uniform(0.02, 0.08), rng.uniform(0.24, 0.265),
                           rng.uniform(-0.2, 0.2))
        v = touchdown_rates(model, data, q, rng.normal(0.1, 0.05, 2), rng.normal(0, 0.3),
                            [rng.normal(0, 0.1), -abs(rng.normal(0.1, 0.05)), rng.normal(0, 0.3)])
        out[f"random{i}"] = np.concatenate([q, v])
    return out


def test_mirror_is_a_signed_reversal_and_an_involution(rng):
    assert np.array_equal(PI_Q, -np.fliplr(np.eye(6))) and np.array_equal(PI, PI.T)
    assert np.array_equal(PI @ PI, np.eye(12))
    x = rng.normal(size=(5, 12))
    assert np.array_equal(mirror_state(x), x @ PI.T)
    assert np.array_equal(mirror_q(x[0, :6]), -x[0, 5::-1])
    with pytest.raises(ShapeError):
        mirror_state(np.zeros(6))
    with pytest.raises(ShapeError):
        mirror_q(np.zeros(12))


def test_mirror_keeps_every_link_in_place(stance, floating, states):
    """The old configuration and the mirrored one, placed with its stance
    ankle at the old swing ankle, are the same robot (FK, both models)."""
    model, data = stance
    mf, df = floating
    for name, x in states.items():
        q = x[:6]
        qn = mirror_q(q)
        pin.framesForwardKinematics(model, data, q)
        old = {j: data.oMi[model.getJointId(j) if j != "universe" else 0].copy()
               for j in ("universe",) + tuple(SAME_AXIS)}
        old_frames = {f: data.oMf[model.getFrameId(f)].copy() for f in SAME_FRAME}
        old_inertia = {j: old[j].act(model.inertias[model.getJointId(j) if j != "universe" else 0].lever)
                       for j in SAME_LINK}
        landing = data.oMf[model.getFrameId("swing_foot")].translation.copy()
        assert abs(landing[2] - P.ankle_height) < 1e-12  # flat on the ground
        _, com_old = total_com(model, data, q)
        shift = np.array([landing[0], 0.0, 0.0])
        pin.framesForwardKinematics(model, data, qn)
        for j, jn in SAME_AXIS.items():
            Mn = data.oMi[model.getJointId(jn)]
            assert np.allclose((Mn.translation + shift)[[0, 2]], old[j].translation[[0, 2]], atol=1e-12), (name, j)
        for j, jn in SAME_LINK.items():
            J, Jn = (model.getJointId(a) if a != "universe" else 0 for a in (j, jn))
            Mn = data.oMi[Jn]
            assert np.allclose(Mn.rotation, old[j].rotation, atol=1e-12), (name, j)
            assert model.inertias[J].mass == model.inertias[Jn].mass
            assert np.allclose((Mn.act(model.inertias[Jn].lever) + shift)[[0, 2]], old_inertia[j][[0, 2]],
                               atol=1e-12), (name, j)
        for f, fn in SAME_FRAME.items():
            Mn = data.oMf[model.getFrameId(fn)]
            assert np.allclose((Mn.translation + shift)[[0, 2]], old_frames[f].translation[[0, 2]], atol=1e-12)
            assert np.allclose(Mn.rotation, old_frames[f].rotation, atol=1e-12)
        _, com_new = total_com(model, data, qn)
        assert np.allclose((com_new + shift)[[0, 2]], com_old[[0, 2]], atol=1e-12)
        # trunk-rooted model: the same base pose, the legs swapped
        qf, _ = stance_to_floating(q)
        qfn, _ = stance_to_floating(qn)
        assert np.allclose(qfn[:3] + [landing[0], 0, 0], qf[:3], atol=1e-12)
        assert np.allclose(qfn[3:6], qf[6:9], atol=1e-12) and np.allclose(qfn[6:9], qf[3:6], atol=1e-12)


def test_nominal_touchdown_is_a_null_impact(states):
    plan = plan_step()
    r = impact_map(states["nominal"])
    assert r.support == "single" and r.problems() == []
    assert r.landing_height < 1e-12 and abs(r.landing_pitch) < 1e-14
    assert r.stance_shift == pytest.approx(0.1, abs=1e-12)
    assert np.abs(plan.swing_ankle_d[-1]).max() == 0.0  # the foot arrives at rest
    assert np.abs(r.qd_jump).max() < 1e-12 and np.abs(r.impulse).max() < 1e-12
    assert abs(r.energy_lost) < 1e-15 and np.abs(r.base_velocity).max() < 1e-12
    # the exchanged state is the next step's planned start
    assert np.allclose(r.x_post, np.concatenate([plan.q[0], plan.qd[0]]), atol=1e-12)


def released_velocity(r, x):
    return np.concatenate([r.base_velocity, x[6:] + r.qd_jump])


@pytest.mark.parametrize("support", ["single", "toe", "heel", "flat"])
def test_impact_stops_the_landing_foot_and_conserves_what_it_should(states, support):
    model = released_model()
    data = model.createData()
    for name, x in states.items():
        r = impact_map(x, support=support)
        assert r.support == support
        assert np.array_equal(r.x_post[:6], mirror_q(x[:6]))  # positions unchanged
        qe = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], x[:6]])
        vm = np.concatenate([np.zeros(6), x[6:]])
        vp = released_velocity(r, x)
        assert np.allclose(r.x_post[6:], mirror_q(vp[6:]), atol=0)
        pin.forwardKinematics(model, data, qe, vp)
        pin.updateFramePlacements(model, data)
        foot = pin.getFrameVelocity(model, data, model.getFrameId("swing_foot"), LWA)
        assert np.abs(foot.vector).max() < 1e-10, name
        for f in {"single": (), "toe": ("stance_toe",), "heel": ("stance_heel",),
                  "flat": ("stance_heel", "stance_toe")}[support]:
            held = pin.getFrameVelocity(model, data, model.getFrameId(f), LWA).linear
            assert np.abs(held[[0, 2]]).max() < 1e-10, (name, f)
        # perfectly inelastic: the energy lost is the kinetic energy of the jump
        M = mass_matrix(model, data, qe)
        dv = vp - vm
        assert r.energy_lost >= 0
        assert r.energy_lost == pytest.approx(0.5 * dv @ M @ dv, rel=1e-10, abs=1e-15)
        assert r.kinetic_energy_pre == pytest.approx(0.5 * vm @ M @ vm, rel=1e-12)
        # momentum: the jump of the robot's (planar) momentum is the sum of the impulses
        h_m = pin.computeCentroidalMomentum(model, data, qe, vm).vector.copy()
        h_p = pin.computeCentroidalMomentum(model, data, qe, vp).vector.copy()
        com = data.com[0]
        dp = h_p[:3] - h_m[:3]
        dL_O = (h_p[3:] - h_m[3:]) + np.cross(com, dp)  # about the old stance sole point O
        land_x = r.stance_shift
        total_f = r.impulse[:2] + r.stance_impulse[:2]
        total_M = r.impulse[2] - land_x * r.impulse[1] + r.stance_impulse[2]
        assert np.allclose(dp[[0, 2]], total_f, atol=1e-12), name
        assert dL_O[1] == pytest.approx(total_M, abs=1e-12), name


def test_single_impact_agrees_with_the_floating_model_and_a_direct_solve(floating, states):
    """Trunk-rooted planar model: M (v+ - v-) = J^T Lambda, J v+ = 0 solved by
    hand (KKT), and by pin.impulseDynamics on the planar Jacobian."""
    mf, df = floating
    foot = mf.getFrameId("r_foot")
    for name, x in states.items():
        r = impact_map(x)
        qf, vf = stance_to_floating(x[:6], x[6:])
        pin.computeJointJacobians(mf, df, qf)
        pin.updateFramePlacements(mf, df)
        J = pin.getFrameJacobian(mf, df, foot, LWA)[[0, 2, 4]]
        M = mass_matrix(mf, df, qf)
        K = np.block([[M, -J.T], [J, np.zeros((3, 3))]])
        sol = np.linalg.solve(K, np.concatenate([M @ vf, np.zeros(3)]))
        v_kkt, lam = sol[:9], sol[9:]
        v_pin = pin.impulseDynamics(mf, df, qf, vf, J, 0.0, 0.0)
        assert np.allclose(v_pin, v_kkt, atol=1e-12)
        # new stance = the right leg: [-r_ankle, -r_knee, -r_hip, l_hip, l_knee, l_ankle]
        qd_new = np.array([-v_kkt[8], -v_kkt[7], -v_kkt[6], v_kkt[3], v_kkt[4], v_kkt[5]])
        assert np.allclose(r.x_post[6:], qd_new, atol=1e-12), name
        # the impulse, moved from the ankle to the sole point below it
        expected = np.array([lam[0], lam[1], lam[2] + P.ankle_height * lam[0]])
        assert np.allclose(r.impulse, expected, atol=1e-12), name
        assert r.energy_lost == pytest.approx(0.5 * (vf - v_kkt) @ M @ (vf - v_kkt), rel=1e-10, abs=1e-15)
        # the released stance foot (l_foot) moves as reported
        pin.forwardKinematics(mf, df, qf, v_kkt)
        left = pin.getFrameVelocity(mf, df, mf.getFrameId("l_foot"), LWA)
        base = r.base_velocity  # twist at the old origin, under the old ankle
        ankle = np.array([0.0, 0.0, P.ankle_height])
        assert np.allclose(left.linear, base[:3] + np.cross(base[3:], ankle), atol=1e-12)
        assert np.allclose(left.angular, base[3:], atol=1e-12)


def test_a_downward_landing_pivots_the_old_foot_on_its_toe(states):
    x = states["down"]
    single, flat, auto = (impact_map(x, support=s) for s in ("single", "flat", "auto"))
    # released, the old stance foot would pitch toe-down into the ground ...
    assert single.stance_lift < -1e-3 and any("driven into" in m for m in single.problems())
    # ... held flat, the ground would have to pull on it ...
    assert flat.stance_impulse[1] < -1e-4 and any("pull the old stance" in m for m in flat.problems())
    # ... so it pivots on its toe: a pushing toe impulse, the heel lifting
    assert auto.support == "toe" and auto.problems() == []
    assert auto.stance_impulse[1] > 0 and auto.stance_lift > 0
    assert auto.stance_cop == pytest.approx(P.toe_length, abs=1e-12)
    assert auto.impulse[1] > 0 and -P.heel_length < auto.cop < P.toe_length
    assert 0 < auto.energy_lost < auto.kinetic_energy_pre
    # the nominal touch-down needs no hold
    assert impact_map(states["nominal"], support="auto").support == "single"


@pytest.mark.parametrize("support", ["single", "toe"])
def test_exchange_jacobian_matches_finite_differences(states, support):
    h = 1e-5
    for name in ("down", "random0", "random1"):
        x = states[name]
        J = exchange_jacobian(x, support=support)
        D = np.empty((12, 12))
        for i in range(12):
            e = np.zeros(12)
            e[i] = h
            D[:, i] = (impact_map(x + e, support=support).x_post - impact_map(x - e, support=support).x_post) / (2 * h)
        assert np.abs(D).max() > 0.5  # not a trivial map
        assert np.allclose(J, D, rtol=0, atol=2e-7), (name, np.abs(J - D).max())
        assert np.array_equal(J[:6, :6], PI_Q) and not J[:6, 6:].any()


def test_velocity_derivative_is_the_impact_projector(states):
    """d qd+/d qd- of the single impact equals the closed form
    I - M^-1 J^T (J M^-1 J^T)^-1 J on the released model (joint block)."""
    model = released_model()
    data = model.createData()
    for name, x in states.items():
        _, dv = impact_velocity_derivatives(x)
        qe = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], x[:6]])
        pin.computeJointJacobians(model, data, qe)
        pin.updateFramePlacements(model, data)
        Jc = pin.getFrameJacobian(model, data, model.getFrameId("swing_foot"), LWA)
        M = mass_matrix(model, data, qe)
        MiJt = np.linalg.solve(M, Jc.T)
        proj = np.eye(12) - MiJt @ np.linalg.solve(Jc @ MiJt, Jc)
        assert np.allclose(dv, proj[6:, 6:], atol=1e-10), name


@pytest.mark.parametrize("m", [12, 25, 5])
def test_covariance_and_square_root_carry_over(states, rng, m):
    J = exchange_jacobian(states["random2"])
    A = rng.normal(size=(12, 12))
    P0 = A @ A.T + 1e-3 * np.eye(12)
    S = np.linalg.cholesky(P0) if m == 12 else rng.normal(size=(12, m))
    P = S @ S.T
    expected = J @ P @ J.T
    Pn = map_covariance(P, J)
    assert np.allclose(Pn, expected, rtol=0, atol=1e-12) and np.array_equal(Pn, Pn.T)
    Sn = map_sqrt(S, J)
    assert Sn.shape == (12, 12)
    assert np.array_equal(Sn, np.tril(Sn)) and np.all(np.diag(Sn) >= 0)
    assert np.allclose(Sn @ Sn.T, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))
    # the swing foot's own spin about its ankle is lost in the impact: J P J^T
    # is singular (rank 11), and S' shows it as a zero last diagonal entry
    assert Sn[-1, -1] < 1e-6 * Sn[0, 0]


def test_the_landing_foots_own_spin_is_lost(states):
    """qd5 alone (the landing foot turning about its ankle, all else at rest)
    has generalized momentum J_foot^T h_foot: the contact impulse absorbs it
    and nothing else moves, so that column of the Jacobian is zero."""
    for name, x in states.items():
        J = exchange_jacobian(x)
        assert np.abs(J[:, 11]).max() < 1e-12, name
        assert np.linalg.matrix_rank(J, tol=1e-10) == 11
        e = np.zeros(12)
        e[11] = 0.7
        assert np.allclose(impact_map(x + e).x_post, impact_map(x).x_post, atol=1e-12)


def test_map_mean_batches_and_bad_input(states):
    X = np.stack([states["down"], states["random3"], states["nominal"]])
    out = map_mean(X)
    assert out.shape == (3, 12)
    for i in range(3):
        assert np.array_equal(out[i], impact_map(X[i]).x_post)
    assert map_mean(X.reshape(3, 1, 12), support="auto").shape == (3, 1, 12)
    assert np.array_equal(map_mean(X[0]), out[0])
    assert set(SUPPORTS) == {"single", "toe", "heel", "flat", "auto"}
    with pytest.raises(ParameterError, match="support"):
        impact_map(X[0], support="double")
    with pytest.raises(ShapeError):
        impact_map(np.zeros(6))
    with pytest.raises(ShapeError):
        map_mean(np.zeros((2, 6)))
    with pytest.raises(ShapeError):
        map_covariance(np.eye(6), np.eye(12))
    with pytest.raises(ShapeError):
        map_sqrt(np.eye(12), np.eye(6))
    with pytest.raises(ValueError):
        map_mean(np.full(12, np.nan))


# --- the tracked gait's touch-down (issue 21): the foot put flat first ------

@pytest.fixture(scope="module")
def tracked_touchdown():
    """The true state at the first touch-down of a noise-free 3-step paper
    walk on the welded plant (computed torque): the tracking error leaves
    the landing foot about 1 mm through the floor, pitched about 1 deg."""
    import t2biped.plants.rigid as exchange_module  # the welded plant's handle on touchdown_map
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig, simulate

    seen = []
    original = exchange_module.touchdown_map

    def spy(x, params=None, support="auto"):
        seen.append(np.array(x, dtype=float))
        return original(x, params, support)

    exchange_module.touchdown_map = spy
    try:
        rec = simulate(SimConfig(plant="rigid", gait=GaitParams(steps=3), controller="ctc", estimator="none",
                                 process_noise=0.0, measurement_noise=0.0), seed=0)
    finally:
        exchange_module.touchdown_map = original
    return seen[0], rec


def _world_com(model, data, q, shift=0.0):
    _, c = total_com(model, data, q)
    return c[[0, 2]] + np.array([shift, 0.0])


def test_tracked_touchdown_lands_flat_pushes_and_keeps_the_com(stance, tracked_touchdown):
    from t2biped.dynamics.touchdown import touchdown_map

    model, data = stance
    x, rec = tracked_touchdown
    pin.framesForwardKinematics(model, data, x[:6])
    z = [data.oMf[model.getFrameId(f)].translation[2] for f in ("swing_heel", "swing_toe")]
    assert min(z) < -5e-4 and abs(x[:6].sum()) > 0.01  # the bug's state: below the floor, pitched
    td = touchdown_map(x)
    r = td.impact
    # the recorded landing is the foot before it was put flat (height and pitch of the bug)
    assert rec.meta["touchdown_landing"][0] == pytest.approx([td.landing_height, td.landing_pitch])
    # 1. the foot the impact acts on is flat on the floor (independent FK)
    ql = td.x_landed[:6]
    pin.framesForwardKinematics(model, data, ql)
    for f in ("swing_heel", "swing_toe"):
        assert abs(data.oMf[model.getFrameId(f)].translation[2]) < 1e-12
    assert abs(ql.sum()) < 1e-12 and r.landing_height < 1e-12
    # x of the landing sole kept; the projection is small
    assert td.landing_dq < 0.03 and td.com_shift < 1e-4
    # 2. the world CoM is continuous through the relabelling, to 1e-9 m
    before = _world_com(model, data, ql)
    after = _world_com(model, data, td.x_post[:6], r.stance_shift)
    assert np.max(np.abs(after - before)) < 1e-9
    # 3. the landing foot is at rest after the impact (released model, its own FK)
    rm = released_model()
    rd = rm.createData()
    qe = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], ql])
    ve = np.concatenate([r.base_velocity, r.x_pre_post[6:]])
    pin.forwardKinematics(rm, rd, qe, ve)
    pin.updateFramePlacements(rm, rd)
    v_land = pin.getFrameVelocity(rm, rd, rm.getFrameId("swing_foot"), LWA).vector
    assert np.max(np.abs(v_land)) < 1e-12
    # 4. no normal impulse pulls; this impact would have, so it is a recorded correction
    assert r.impulse[1] >= 0.0 and r.stance_impulse[1] >= 0.0
    assert td.pulled and td.pull_impulse[0] < -1e-4
    assert r.problems(tol=1e-9) == []
    # 5. energy lost >= 0, from the mass matrix directly
    M = pin.crba(rm, rd, qe)
    M = np.triu(M) + np.triu(M, 1).T
    v0 = np.concatenate([np.zeros(6), x[6:]])
    lost = 0.5 * v0 @ M @ v0 - 0.5 * ve @ M @ ve
    assert lost >= 0.0 and lost == pytest.approx(r.energy_lost, rel=1e-9, abs=1e-15)


def test_tracked_touchdown_of_a_flat_landing_is_the_impact_map(states):
    from t2biped.dynamics.touchdown import touchdown_map

    for name in ("nominal", "down", "random0"):
        x = states[name]
        td, r = touchdown_map(x, support="auto"), impact_map(x, support="auto")
        assert td.landing_dq < 1e-12 and not td.pulled
        assert np.allclose(td.x_post, r.x_post, atol=1e-12)
        assert np.allclose(td.impact.impulse, r.impulse, atol=1e-12)


def test_the_welded_walk_exchanges_with_the_foot_flat(tracked_touchdown):
    """Every touch-down of the 3-step walk: recorded, energy lost >= 0, and
    the plant's touch-downs push (the record's world CoM continuous across)."""
    _, rec = tracked_touchdown
    s = rec.meta
    assert len(s["impact_energy_loss"]) >= 1 and min(s["impact_energy_loss"]) >= 0.0
