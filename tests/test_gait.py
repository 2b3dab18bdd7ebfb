"""Tests of t2biped.gaits.paper_step against independent oracles: Pinocchio forward
kinematics (model.landmarks), finite differences, and the boundary
conditions the paper's step must meet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.gaits.paper_step import (
    DEFAULT_GAIT,
    GaitParams,
    cartesian_plan,
    leg_fk,
    leg_ik,
    leg_ik_derivatives,
    lift_profile,
    plan_at,
    plan_step,
    planar_fk,
    set_trunk_pitch,
    timing_profile,
    trunk_com_x,
    trunk_reference,
)
from t2biped.robot.model import landmarks
from t2biped.robot.params import DEFAULT_PARAMS

P = DEFAULT_PARAMS
PROFILES = [("quintic", "sextic"), ("quintic", "quartic"), ("cubic", "sextic"), ("cubic", "quartic")]


@pytest.fixture(scope="module")
def plan():
    return plan_step()


def xz(v: np.ndarray) -> np.ndarray:
    return v[[0, 2]]


def test_sampling_matches_the_paper(plan):
    assert DEFAULT_GAIT.samples == 41 and len(plan) == 41
    assert plan.t[0] == 0.0 and plan.t[-1] == 1.0
    assert np.allclose(np.diff(plan.t), 0.025, rtol=0, atol=1e-15)
    for name in ("q", "qd", "qdd"):
        assert getattr(plan, name).shape == (41, 6)
    for name in ("hip", "hip_d", "hip_dd", "swing_ankle", "swing_ankle_d", "swing_ankle_dd"):
        assert getattr(plan, name).shape == (41, 2)


def test_pinocchio_fk_reproduces_the_planned_positions(stance, plan):
    model, data = stance
    for k in range(len(plan)):
        marks = landmarks(model, data, plan.q[k])
        assert np.allclose(xz(marks["hip"]), plan.hip[k], rtol=0, atol=1e-12)
        assert np.allclose(xz(marks["swing_ankle"]), plan.swing_ankle[k], rtol=0, atol=1e-12)
        # Independent of the angle sums: a flat swing sole has heel and toe
        # at one height, an upright trunk has its CoM straight above the hip.
        assert marks["swing_heel"][2] == pytest.approx(marks["swing_toe"][2], abs=1e-12)
        assert marks["trunk_com"][0] == pytest.approx(marks["hip"][0], abs=1e-12)
        # The stance sole is welded flat on the ground.
        assert marks["heel"][2] == pytest.approx(0.0, abs=1e-15)


def test_trunk_upright_and_swing_foot_flat(plan):
    assert np.allclose(plan.trunk_pitch, 0.0, atol=1e-14)
    assert np.allclose(plan.swing_foot_pitch, 0.0, atol=1e-14)
    assert np.allclose(plan.qd[:, :3].sum(1), 0.0, atol=1e-12)
    assert np.allclose(plan.qd.sum(1), 0.0, atol=1e-12)
    assert np.allclose(plan.qdd.sum(1), 0.0, atol=1e-11)


def test_boundary_conditions(plan):
    g, h = DEFAULT_GAIT, P.ankle_height
    assert np.allclose(plan.hip[0], [g.hip_start, g.hip_height], atol=1e-15)
    assert np.allclose(plan.hip[-1], [g.hip_end, g.hip_height], atol=1e-15)
    assert np.allclose(plan.swing_ankle[0], [g.swing_start, h], atol=1e-15)
    assert np.allclose(plan.swing_ankle[-1], [g.swing_end, h], atol=1e-15)
    # The paper's travels: hip 0.1 m over the default sole, swing ankle 0.2 m.
    assert (g.hip_start, g.hip_end) == (-P.heel_length, P.toe_length)
    assert g.hip_end - g.hip_start == pytest.approx(0.10)
    assert g.swing_end - g.swing_start == pytest.approx(0.20)
    # Peak lift at mid-step and the sole above the ground in between.
    mid = plan_at(0.5)
    assert mid.swing_ankle[0, 1] == pytest.approx(h + g.swing_height, abs=1e-15)
    assert np.all(plan.swing_ankle[1:-1, 1] > h)
    # Quintic + sextic swing: the foot is at rest at both ends, with zero
    # acceleration; the hip walks through at constant speed.
    for k in (0, -1):
        for name in ("swing_ankle_d", "swing_ankle_dd", "hip_dd"):
            assert np.allclose(getattr(plan, name)[k], 0.0, atol=1e-12), (name, k)
    rest = plan_step(g.replace(hip_profile="quintic"))
    for k in (0, -1):
        for name in ("qd", "qdd", "hip_d", "hip_dd"):
            assert np.allclose(getattr(rest, name)[k], 0.0, atol=1e-12), (name, k)


@pytest.mark.parametrize("profile,lift", PROFILES)
def test_profiles_are_rest_to_rest(profile, lift):
    ends = np.array([0.0, 1.0])
    s, ds, dds = timing_profile(ends, profile)
    b, db, ddb = lift_profile(ends, lift)
    assert np.allclose(s, [0, 1]) and np.allclose(ds, 0) and np.allclose(b, 0) and np.allclose(db, 0)
    assert lift_profile(0.5, lift)[0] == pytest.approx(1.0)
    assert timing_profile(0.5, profile)[0] == pytest.approx(0.5)
    # Only the quintic/sextic also start with zero acceleration.
    assert np.allclose(dds, 0) == (profile == "quintic")
    assert np.allclose(ddb, 0) == (lift == "sextic")
    plan = plan_step(GaitParams(profile=profile, hip_profile=profile, lift_profile=lift))
    assert np.allclose(plan.qd[[0, -1]], 0.0, atol=1e-12)


def test_linear_hip_walks_at_constant_speed():
    gait = GaitParams()  # default: hip "linear", swing ankle "quintic"
    plan = plan_step(gait)
    speed = (gait.hip_end - gait.hip_start) / gait.step_time
    assert np.allclose(plan.hip_d[:, 0], speed) and np.allclose(plan.hip_dd, 0.0)
    assert np.allclose(plan.swing_ankle_d[[0, -1]], 0.0)  # the flat foot lifts off and lands at rest
    s, ds, dds = timing_profile(np.array([0.0, 0.3, 1.0]), "linear")
    assert np.allclose(s, [0, 0.3, 1]) and np.allclose(ds, 1) and np.allclose(dds, 0)


def _fd(f, t, h):
    """Fourth-order central differences (first, second derivative) of f at t."""
    f2, f1, f0, fm1, fm2 = (f(t + k * h) for k in (2, 1, 0, -1, -2))
    d1 = (-f2 + 8 * f1 - 8 * fm1 + fm2) / (12 * h)
    d2 = (-f2 + 16 * f1 - 30 * f0 + 16 * fm1 - fm2) / (12 * h * h)
    return d1, d2


@pytest.mark.parametrize("profile,lift", PROFILES)
def test_analytic_derivatives_match_finite_differences(profile, lift):
    gait = GaitParams(profile=profile, lift_profile=lift)
    t = np.linspace(0.005, 0.995, 397)
    h = 1e-3
    plan = plan_at(t, gait)
    dq, ddq = _fd(lambda s: plan_at(s, gait).q, t, h)
    assert np.abs(dq - plan.qd).max() < 1e-7
    assert np.abs(ddq - plan.qdd).max() < 1e-6
    for name in ("hip", "swing_ankle"):
        d1, d2 = _fd(lambda s: cartesian_plan(s, gait)[name], t, h)
        assert np.abs(d1 - getattr(plan, name + "_d")).max() < 1e-8
        assert np.abs(d2 - getattr(plan, name + "_dd")).max() < 1e-6
    # The check has teeth: qdd is not negligible next to the tolerance.
    assert np.abs(plan.qdd).max() > 1.0


def test_knees_bend_forward_everywhere():
    plan = plan_at(np.linspace(0.0, 1.0, 2001))
    assert np.all(plan.q[:, 1] < 0)  # stance knee (reversed chain)
    assert np.all(plan.q[:, 4] > 0)  # swing knee
    # hip_height is chosen so that both knees stay bent by >= 0.3 rad.
    assert plan.knee_bend.min() > 0.3
    # Knee forward: with d = ankle - hip (pointing down) and e = knee - hip,
    # d_x e_z - d_z e_x > 0 puts the knee on the +x side of the hip-ankle line.
    a = np.cumsum(plan.q, axis=1)
    stance_knee = np.stack([P.shank_length * np.sin(a[:, 0]), P.ankle_height + P.shank_length * np.cos(a[:, 0])], 1)
    swing_knee = plan.hip + P.thigh_length * np.stack([-np.sin(a[:, 3]), -np.cos(a[:, 3])], axis=1)
    for ankle, knee in (([0.0, P.ankle_height], stance_knee), (plan.swing_ankle, swing_knee)):
        d, e = ankle - plan.hip, knee - plan.hip
        assert np.all(d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0] > 0)


def test_default_step_is_periodic(plan):
    # At touch-down the robot is the lift-off pose with the legs swapped.
    assert np.allclose(plan.q[-1], -plan.q[0][::-1], atol=1e-14)


def test_leg_ik_round_trip_and_errors(rng):
    L1, L2 = 0.13, 0.11
    r = rng.uniform(abs(L1 - L2) + 1e-3, L1 + L2 - 1e-3, 200)
    ang = rng.uniform(-1.2, 1.2, 200)
    dx, dz = -r * np.sin(ang), -r * np.cos(ang)
    phi1, phi2 = leg_ik(dx, dz, L1, L2)
    assert np.allclose(leg_fk(phi1, phi2, L1, L2), np.stack([dx, dz], 1), atol=1e-14)
    assert np.all(phi2 - phi1 > 0)
    # Jacobian rates against a finite difference of the IK itself.
    v = rng.normal(size=(200, 2))
    phid, _ = leg_ik_derivatives(phi1, phi2, v, np.zeros((200, 2)), L1, L2)
    h = 1e-6
    p1, p2 = leg_ik(dx + h * v[:, 0], dz + h * v[:, 1], L1, L2)
    m1, m2 = leg_ik(dx - h * v[:, 0], dz - h * v[:, 1], L1, L2)
    assert np.allclose(phid, np.stack([p1 - m1, p2 - m2], 1) / (2 * h), atol=1e-6)
    with pytest.raises(ValueError, match=r"swing leg at index \(1,\).*out of reach"):
        leg_ik([0.0, 0.3], [-0.2, -0.1], L1, L2, what="swing leg")
    with pytest.raises(ValueError, match="out of reach"):
        leg_ik(0.0, -0.01, L1, L2)  # inside the inner circle |L1 - L2|
    with pytest.raises(ValueError, match="singular"):
        leg_ik_derivatives(0.0, 0.0, [0.1, 0.0], [0.0, 0.0], L1, L2)


def test_unreachable_plan_names_the_leg():
    with pytest.raises(ValueError, match="stance leg.*out of reach.*hip_height"):
        plan_step(GaitParams(hip_height=0.275))
    with pytest.raises(ValueError, match="swing leg.*out of reach"):
        plan_step(GaitParams(swing_start=-0.2))
    with pytest.raises(ValueError, match="t must lie"):
        plan_at(1.1)


def test_trunk_reference_round_trip(stance, plan, rng):
    model, data = stance
    l_c = P.trunk_com_fraction * P.trunk_length
    for k in rng.choice(len(plan), 10, replace=False):
        hip_x = plan.hip[k, 0]
        x_tc = hip_x + rng.uniform(-0.9, 0.9) * l_c * math.sin(0.5)
        theta = trunk_reference(x_tc, hip_x)
        q = set_trunk_pitch(plan.q[k], theta)
        marks = landmarks(model, data, q)
        assert marks["trunk_com"][0] == pytest.approx(x_tc, abs=1e-12)
        assert trunk_com_x(q) == pytest.approx(x_tc, abs=1e-12)
        # Only the trunk leans: the legs follow the plan.
        assert np.allclose(xz(marks["hip"]), plan.hip[k], atol=1e-12)
        assert np.allclose(xz(marks["swing_ankle"]), plan.swing_ankle[k], atol=1e-12)
        assert marks["swing_heel"][2] == pytest.approx(marks["swing_toe"][2], abs=1e-12)
        assert np.allclose(q[[0, 1, 4, 5]], plan.q[k, [0, 1, 4, 5]])
        assert q[3] == pytest.approx(plan.q[k, 3] - theta)
    # Rates transform the same way (the map is affine with unit slope).
    qd = set_trunk_pitch(plan.qd, 0.3)
    assert np.allclose(qd[:, :3].sum(1), 0.3) and np.allclose(qd[:, 2:4].sum(1), plan.qd[:, 2:4].sum(1))


def test_trunk_reference_saturates_and_validates():
    hip_x = np.array([0.0, 0.01, -0.02])
    far = trunk_reference(hip_x + 1.0, hip_x)
    assert np.allclose(far, 0.5)
    assert np.allclose(trunk_reference(hip_x - 1.0, hip_x, max_lean=0.2), -0.2)
    assert np.allclose(trunk_reference(hip_x, hip_x), 0.0)
    with pytest.raises(ValueError, match="x_trunk_com"):
        trunk_reference(float("nan"), 0.0)
    with pytest.raises(ParameterError, match="max_lean"):
        trunk_reference(0.0, 0.0, max_lean=2.0)


def test_planar_fk_matches_pinocchio(stance, rng):
    model, data = stance
    q = rng.uniform(-0.8, 0.8, (20, 6))
    fk = planar_fk(q)
    for i in range(20):
        marks = landmarks(model, data, q[i])
        for name in ("hip", "swing_ankle", "trunk_com"):
            assert np.allclose(fk[name][i], xz(marks[name]), atol=1e-14)


BAD_FIELDS = [
    ("step_time", 0.0), ("step_time", -1.0), ("dt", 0.0), ("dt", -0.025), ("dt", 2.0), ("dt", 0.03),
    ("hip_height", 0.0), ("swing_height", -0.01), ("max_lean", 0.0), ("max_lean", 2.0),
    ("trunk_pitch", 1.6), ("profile", "steps"), ("hip_profile", "jump"), ("lift_profile", "sine"),
    ("hip_start", float("nan")), ("swing_end", float("inf")), ("hip_end", "0.07"), ("dt", True),
]


@pytest.mark.parametrize("name,value", BAD_FIELDS)
def test_invalid_gait_params_are_named(name, value):
    with pytest.raises(ParameterError, match=f"GaitParams.{name}"):
        GaitParams(**{name: value})


def test_gait_params_dict_round_trip():
    g = GaitParams(hip_height=0.26, profile="cubic")
    assert GaitParams.from_dict(g.to_dict()) == g
    assert g.replace(dt=0.01).samples == 101
    with pytest.raises(ParameterError, match="unknown"):
        GaitParams.from_dict({"step_length": 0.2})
