"""Sampled-loop stability about the plan: computed torque is stable at
T = 0.025 s, the independent-joint PID is not, and the linear prediction
agrees with the nonlinear simulation."""

import numpy as np
import pytest

from t2biped.control.joint import PID, PIDGains, feedforward_torques
from t2biped.control.stability import computed_torque_radius, pid_radius, search_pid_gains
from t2biped.dynamics.process import BipedProcess
from t2biped.gaits.paper_step import plan_step
from t2biped.robot.model import stance_model


@pytest.fixture(scope="module")
def setup():
    model = stance_model()
    return BipedProcess(model), plan_step(), model


def test_computed_torque_is_stable_along_the_gait(setup):
    process, plan, _ = setup
    radii = [computed_torque_radius(process, plan.q[k], plan.qd[k], plan.qdd[k]) for k in (0, 20, 40)]
    assert max(radii) < 0.9


def test_default_pid_is_unstable_and_falls_under_tiny_noise(setup):
    process, plan, model = setup
    pid = PID.from_model(model, plan.q[0], 0.025, PIDGains())
    assert pid_radius(process, plan.q[0], plan.qd[0], plan.qdd[0], pid) > 1.1
    # the nonlinear loop agrees: a 1e-4 rad kick grows instead of dying out
    ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    x = np.concatenate([plan.q[0], plan.qd[0]])
    x[0] += 1e-4
    for k in range(12):
        tau = pid(x[:6], x[6:], plan.q[k], plan.qd[k], ff[k])
        x = process(x, tau)
    error = np.abs(x[:6] - plan.q[12]).max()
    assert error > 1e-3


def test_radius_matches_a_scalar_closed_form():
    """One joint, no gravity: x+ = [[1, T], [0, 1]] x + [T^2/2, T] u / I under
    PD u = -kp q - kd v has the closed-form characteristic polynomial."""
    import pinocchio as pin

    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "j")
    model.appendBodyToJoint(joint, pin.Inertia(1.0, np.zeros(3), np.diag([0.5, 0.5, 0.5])), pin.SE3.Identity())
    model.gravity = pin.Motion.Zero()
    process = BipedProcess(model, dt=0.1, substeps=4)
    pid = PID(kp=np.array([2.0]), ki=np.array([0.0]), kd=np.array([0.3]), dt=0.1)
    T, inertia = 0.1, 0.5
    A = np.array([[1, T], [0, 1]]) - np.outer([T**2 / 2 / inertia, T / inertia], [2.0, 0.3])
    expected = max(abs(np.linalg.eigvals(A)).max(), 1.0)  # the unused integrator adds a pole at 1
    got = pid_radius(process, np.zeros(1), np.zeros(1), np.zeros(1), pid)
    assert got == pytest.approx(expected, rel=1e-6)


def test_pid_search_runs_and_improves_on_the_default(setup):
    process, plan, model = setup
    default = PID.from_model(model, plan.q[0], 0.025)
    radius, pid = search_pid_gains(process, plan, samples=(0, 40), restarts=1)
    assert radius < max(pid_radius(process, plan.q[k], plan.qd[k], plan.qdd[k], default) for k in (0, 40))
    assert radius > 1.0  # still no stabilizing independent-joint PID
