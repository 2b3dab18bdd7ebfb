import numpy as np
import pinocchio as pin
import pytest

from t2biped.control.joint import PID, ComputedTorqueGains, PIDGains, computed_torque, feedforward_torques
from t2biped.errors import ParameterError
from t2biped.gaits.paper_step import plan_step
from t2biped.robot.model import mass_matrix
from t2biped.sim import SimConfig, simulate, summarize


def test_computed_torque_is_eq_33(stance, rng):
    model, data = stance
    gains = ComputedTorqueGains(kp=49.0, kv=14.0)
    for _ in range(20):
        q, v, q_d, v_d, a_d = (rng.normal(scale=0.4, size=6) for _ in range(5))
        tau = computed_torque(model, data, q, v, q_d, v_d, a_d, gains)
        a_cmd = a_d + 14.0 * (v_d - v) + 49.0 * (q_d - q)
        assert np.allclose(tau, pin.rnea(model, data, q, v, a_cmd), atol=1e-12)
        # the plant then accelerates exactly as commanded (continuous time)
        assert np.allclose(pin.aba(model, data, q, v, tau), a_cmd, atol=1e-9)


def test_pid_gains_and_law(stance):
    model, _ = stance
    q0 = plan_step().q[0]
    pid = PID.from_model(model, q0, 0.025, PIDGains(natural_frequency=8.0, damping_ratio=0.7, integral_frequency=3.0))
    inertia = 1.0 / np.diag(np.linalg.inv(mass_matrix(model, model.createData(), q0)))
    assert np.allclose(pid.kp, 64.0 * inertia) and np.allclose(pid.kd, 2 * 0.7 * 8.0 * inertia)
    assert np.allclose(pid.ki, 3.0 * pid.kp)
    e = np.full(6, 0.01)
    tau1 = pid(np.zeros(6), np.zeros(6), e, np.zeros(6), tau_ff=1.0)
    assert np.allclose(tau1, 1.0 + pid.kp * 0.01 + pid.ki * 0.01 * 0.025)
    tau2 = pid(np.zeros(6), np.ones(6), e, np.zeros(6))
    assert np.allclose(tau2, pid.kp * 0.01 + pid.ki * 0.02 * 0.025 - pid.kd)
    with pytest.raises(ParameterError, match="natural_frequency"):
        PIDGains(natural_frequency=-1.0)


def test_feedforward_is_the_plan_inverse_dynamics(stance):
    model, data = stance
    plan = plan_step()
    ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    k = 17
    M = mass_matrix(model, data, plan.q[k])
    h = pin.nonLinearEffects(model, data, plan.q[k], plan.qd[k])
    assert np.allclose(ff[k], M @ plan.qdd[k] + h, atol=1e-12)


def test_noise_free_pid_walks_like_the_uncompensated_gait():
    clean = dict(estimator="none", process_noise=0.0, measurement_noise=0.0)
    pid = summarize(simulate(SimConfig(controller="pid", **clean)))
    ctc = summarize(simulate(SimConfig(controller="ctc", **clean)))
    assert pid["mzsm"] == pytest.approx(ctc["mzsm"], abs=0.003)
