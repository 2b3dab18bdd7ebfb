"""Tests of the multi-step walk plan (t2biped.gaits.paper_walk.plan_walk) against
independent truth: the one-step plan bit for bit, and Pinocchio forward
kinematics of the stance model placed at each step's stance ankle, which
must show no jump of any link, of the CoM or of their velocities at the
support exchanges (the joint angles relabel, the world does not move)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.errors import ParameterError
from t2biped.gaits.paper_step import DEFAULT_GAIT, GaitParams, plan_step
from t2biped.gaits.paper_walk import LEGS, plan_walk
from t2biped.robot.model import total_com
from t2biped.robot.params import DEFAULT_PARAMS

P = DEFAULT_PARAMS
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
FIELDS = ("t", "q", "qd", "qdd", "hip", "hip_d", "hip_dd", "swing_ankle", "swing_ankle_d", "swing_ankle_dd")
GAITS = [GaitParams(steps=4),
         GaitParams(steps=3, hip_profile="quintic"),
         GaitParams(steps=3, profile="cubic", hip_profile="cubic", lift_profile="quartic")]

#: Physical points of the robot -> the stance-model joint whose frame origin
#: lies on that axis, for each role of the leg.
POINTS = {("hip", None): "stance_hip",
          ("knee", "stance"): "stance_knee", ("ankle", "stance"): "stance_ankle",
          ("knee", "swing"): "swing_knee", ("ankle", "swing"): "swing_ankle"}
#: Link carried by each stance-model joint (universe: the welded stance foot).
LINKS = {"universe": ("foot", "stance"), "stance_ankle": ("shank", "stance"),
         "stance_knee": ("thigh", "stance"), "stance_hip": ("trunk", None),
         "swing_hip": ("thigh", "swing"), "swing_knee": ("shank", "swing"), "swing_ankle": ("foot", "swing")}


def world_geometry(model, data, q, qd, stance_x, stance_leg):
    """World (x, z) positions and velocities of joint axes and link CoMs,
    and the total CoM, keyed by physical leg (0, 1) instead of role."""
    pin.forwardKinematics(model, data, q, qd)
    shift = np.array([stance_x, 0.0, 0.0])
    leg = {"stance": stance_leg, "swing": 1 - stance_leg, None: None}
    out = {}
    for (what, role), joint in POINTS.items():
        j = model.getJointId(joint)
        out[what, leg[role]] = (data.oMi[j].translation + shift)[[0, 2]]
        out[what, leg[role], "v"] = pin.getVelocity(model, data, j, LWA).linear[[0, 2]]
    for joint, (what, role) in LINKS.items():
        j = model.getJointId(joint) if joint != "universe" else 0
        com = data.oMi[j].act(model.inertias[j].lever)
        out[what + "_com", leg[role]] = (com + shift)[[0, 2]]
        w = pin.getVelocity(model, data, j, LWA)  # about the joint origin
        vcom = w.linear + np.cross(w.angular, com - data.oMi[j].translation)
        out[what + "_com", leg[role], "v"] = vcom[[0, 2]]
        out[what + "_pitch_rate", leg[role]] = w.angular[1]
    _, com = total_com(model, data, q)
    out["com"] = (com + shift)[[0, 2]]
    return out


@pytest.mark.parametrize("steps", [0, -1, 1.5, True, "2", None])
def test_steps_is_validated(steps):
    with pytest.raises(ParameterError, match="GaitParams.steps"):
        GaitParams(steps=steps)


@pytest.mark.parametrize("change,name", [({"swing_start": -0.09}, "swing_start"),
                                         ({"hip_start": -0.02}, "hip_start"),
                                         ({"profile": "linear"}, "profile")])
def test_several_steps_need_a_periodic_gait(change, name):
    GaitParams(steps=1, **change)  # one step may be anything
    with pytest.raises(ParameterError, match=f"GaitParams.{name}"):
        GaitParams(steps=2, **change)


def test_one_step_walk_is_plan_step_bit_for_bit():
    one, walk = plan_step(), plan_walk()
    assert DEFAULT_GAIT.steps == 1 and len(walk) == len(one) == 41
    for name in FIELDS:
        a, b = getattr(one, name), getattr(walk, name)
        assert a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert np.array_equal(walk.t_step, one.t) and not walk.step_index.any()
    assert not walk.stance_ankle_x.any() and walk.exchanges.size == 0
    # plan_step plans one step whatever gait.steps says
    assert plan_step(GaitParams(steps=5)).q.tobytes() == one.q.tobytes()


@pytest.mark.parametrize("gait", GAITS, ids=lambda g: f"{g.steps}-{g.hip_profile}-{g.profile}")
def test_sampling_and_step_labels(gait):
    walk, one = plan_walk(gait), plan_step(gait)
    n, S = gait.samples, gait.steps
    assert len(walk) == gait.walk_samples == S * (n - 1) + 1
    assert np.allclose(np.diff(walk.t), gait.dt, rtol=0, atol=1e-14)
    assert walk.t[0] == 0.0 and walk.t[-1] == pytest.approx(S * gait.step_time, abs=1e-14)
    assert np.array_equal(walk.exchanges, np.arange(1, S) * (n - 1))
    for s in range(S):
        block = slice(s * (n - 1), (s + 1) * (n - 1))  # the exchange sample opens the next step
        assert np.all(walk.step_index[block] == s)
        assert np.allclose(walk.stance_ankle_x[block], s * 0.1, rtol=0, atol=1e-15)
        assert np.array_equal(walk.t_step[block], one.t[:-1])
        for name in FIELDS[1:]:  # the same joint plan and local geometry every step
            local = getattr(walk, name)[block].copy()
            if name in ("hip", "swing_ankle"):
                local[:, 0] -= s * gait.step_advance
            assert np.allclose(local, getattr(one, name)[:-1], rtol=0, atol=1e-15), (s, name)
    # the very last sample closes the last step at t_step = Tc
    assert walk.step_index[-1] == S - 1 and walk.t_step[-1] == gait.step_time
    assert np.array_equal(walk.q[-1], one.q[-1])
    assert np.array_equal(walk.stance_leg, walk.step_index % 2) and LEGS == ("l", "r")
    assert np.allclose(walk.hip_local, np.concatenate([np.tile(one.hip[:-1], (S, 1)), one.hip[-1:]]), atol=1e-15)
    assert np.allclose(walk.swing_ankle_local[-1], one.swing_ankle[-1], atol=1e-15)


@pytest.mark.parametrize("gait", GAITS, ids=lambda g: f"{g.steps}-{g.hip_profile}-{g.profile}")
def test_world_geometry_is_continuous_at_every_exchange(stance, gait):
    """The touch-down pose of step s - 1 (old labels, old stance ankle) and
    the first sample of step s (new labels, new stance ankle) are the same
    robot in the same place with the same velocities, by Pinocchio FK."""
    model, data = stance
    walk, one = plan_walk(gait), plan_step(gait)
    assert walk.exchanges.size == gait.steps - 1
    for k in walk.exchanges:
        s = walk.step_index[k]
        assert walk.t_step[k] == 0.0 and walk.step_index[k - 1] == s - 1
        before = world_geometry(model, data, one.q[-1], one.qd[-1], (s - 1) * 0.1, (s - 1) % 2)
        after = world_geometry(model, data, walk.q[k], walk.qd[k], walk.stance_ankle_x[k], walk.stance_leg[k])
        assert before.keys() == after.keys() and len(before) == 2 * 5 + 3 * 7 + 1
        for key in before:
            assert np.allclose(before[key], after[key], rtol=0, atol=1e-12), (k, key)
        # and the planned world positions agree with FK on both sides
        assert np.allclose(after["hip", None], walk.hip[k], atol=1e-12)
        assert np.allclose(after["ankle", walk.stance_leg[k]], walk.stance_ankle[k], atol=1e-12)
        assert np.allclose(after["ankle", 1 - walk.stance_leg[k]], walk.swing_ankle[k], atol=1e-12)
        assert np.allclose(after["hip", None, "v"], walk.hip_d[k], atol=1e-12)
        assert np.allclose(before["hip", None, "v"], one.hip_d[-1], atol=1e-12)
        # the joint angles relabel by the mirror q' = -reverse(q) (t2biped.dynamics.exchange)
        assert np.allclose(walk.q[k], -one.q[-1][::-1], atol=1e-14)
        assert np.allclose(walk.qd[k], -one.qd[-1][::-1], atol=1e-12)


def test_world_geometry_has_no_jump_along_the_walk(stance):
    """Sample to sample, no physical point moves more than the fastest one
    does within a step: a relabelled leg would jump by 0.1 m or more."""
    model, data = stance
    walk = plan_walk(GaitParams(steps=4))
    traj = [world_geometry(model, data, walk.q[k], walk.qd[k], walk.stance_ankle_x[k], walk.stance_leg[k])
            for k in range(len(walk))]
    speed = max(np.abs(walk.swing_ankle_d).max(), np.abs(walk.hip_d).max())
    for key in traj[0]:
        if len(key) == 3 or "pitch" in key[0]:
            continue
        x = np.array([g[key] for g in traj])
        assert np.abs(np.diff(x, axis=0)).max() <= 1.2 * speed * walk.gait.dt, key
    # the ankles of the plan itself: each leg stands, swings, stands...
    ankles = walk.ankles
    assert np.abs(np.diff(ankles, axis=0)).max() <= 1.2 * speed * walk.gait.dt
    for k in range(len(walk)):
        assert np.allclose(ankles[k], [traj[k]["ankle", 0], traj[k]["ankle", 1]], atol=1e-12)
    # leg 0 stands on steps 0 and 2 at x = 0 and 0.2, leg 1 on steps 1 and 3
    assert np.allclose(ankles[:41, 0], [0, P.ankle_height]) and np.allclose(ankles[40:81, 1], [0.1, P.ankle_height])
    assert np.allclose(ankles[-1], [[0.4, P.ankle_height], [0.3, P.ankle_height]])
    com = np.array([g["com"] for g in traj])
    assert np.all(np.diff(com[:, 0]) > 0)  # the walk goes forward throughout
    assert com[-1, 0] - com[0, 0] == pytest.approx(0.4, abs=1e-12)
