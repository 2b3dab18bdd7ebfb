"""Whole-body computed torque and the preview walk on both plants (a few steps; the
20-step measurement is `python -m t2biped.walk.measure`, see docs/walking.md)."""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
import pytest

from t2biped.control.whole_body import WholeBodyController, walker_model
from t2biped.gaits.preview import PreviewGaitParams, plan_preview_walk
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.walk.loop import walk_preview

MG = DEFAULT_PARAMS.total_mass * DEFAULT_PARAMS.gravity


@pytest.fixture(scope="module")
def plan():
    return plan_preview_walk(PreviewGaitParams(steps=2))


def _walker_state(plan, k):
    return (np.concatenate([plan.base[k], plan.q[k]]), np.concatenate([plan.base_d[k], plan.qd[k]]),
            np.concatenate([plan.base_dd[k], plan.qdd[k]]))


def test_walker_model_is_the_mujoco_model():
    mujoco = pytest.importorskip("mujoco")
    from t2biped.robot.mjcf import generate_mjcf

    m = mujoco.MjModel.from_xml_string(generate_mjcf())
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    d.qpos[:] = rng.uniform(-0.5, 0.5, 9)
    d.qvel[:] = rng.uniform(-1, 1, 9)
    mujoco.mj_forward(m, d)
    M_mj = np.zeros((9, 9))
    mujoco.mj_fullM(m, d, M_mj)
    w = walker_model()
    wd = w.createData()
    M = pin.crba(w, wd, d.qpos.copy())
    M = np.triu(M) + np.triu(M, 1).T
    np.testing.assert_allclose(M, M_mj, atol=1e-12 * np.abs(M).max())
    h = pin.rnea(w, wd, d.qpos.copy(), d.qvel.copy(), np.zeros(9))
    np.testing.assert_allclose(h, d.qfrc_bias, atol=1e-10 * np.abs(h).max())


def test_projection_is_mass_weighted_and_dynamics_hold(plan):
    ctrl = WholeBodyController()
    k = int(np.flatnonzero(plan.phase == "double")[2])
    qr, vr, ar = _walker_state(plan, k)
    rng = np.random.default_rng(1)
    q = qr + np.concatenate([[0, 0, 0], rng.normal(0, 1e-3, 6)])
    v = vr + np.concatenate([[0, 0, 0], rng.normal(0, 1e-2, 6)])
    s = float(plan.load_share[k])
    tau = ctrl(q, v, qr, vr, ar, np.array([True, True]), s)
    a, f = ctrl.last_acceleration, ctrl.last_forces
    M, h = ctrl.dynamics(q, v)
    J, jdv = ctrl.contact_terms(q, v, [0, 1])
    # equations of motion with the planned contact forces, base unactuated
    np.testing.assert_allclose(M @ a + h, np.concatenate([[0, 0, 0], tau]) + J.T @ f, atol=1e-9)
    np.testing.assert_allclose(J @ a + jdv, 0.0, atol=1e-9)
    # the projection is argmin (a - a_d)^T M (a - a_d) on the constraint: KKT brute force
    a_des = ar + ctrl.gains.kd * (vr - v) + ctrl.gains.kp * (qr - q)
    kkt = np.block([[M, J.T], [J, np.zeros((6, 6))]])
    sol = np.linalg.solve(kkt, np.concatenate([M @ a_des, -jdv]))
    np.testing.assert_allclose(a, sol[:9], atol=1e-9)
    # the load share: the swing foot carries s of the vertical and horizontal force
    assert f[4] == pytest.approx(s * (f[1] + f[4]), rel=1e-9)
    assert f[3] == pytest.approx(s * (f[0] + f[3]), rel=1e-9, abs=1e-12)


def _check_walk(r, steps):
    s = r.summary
    assert not s["fell"], s["fall_cause"]
    assert s["steps_walked"] == steps
    assert s["min_margin_single"] >= 0.02
    assert s["scuffs"] == 0
    assert all(e["com_jump"] < 1e-9 for e in s["exchanges"])
    for name in ("margin", "zmp_true", "cop", "foot_pitch", "swing_clearance", "step_index"):
        assert name in r.arrays


def test_mujoco_walks_three_steps():
    r = walk_preview(PreviewGaitParams(steps=3), "mujoco")
    _check_walk(r, 3)
    assert r.summary["max_flat_foot_pitch_deg"] <= 1.0
    # the ZMP of a MuJoCo run is the CoP of the measured contact forces
    a = r.arrays
    fz = a["foot_fz"]
    cop = np.nansum(a["foot_cop"] * fz, axis=1) / fz.sum(axis=1)
    np.testing.assert_allclose(a["zmp_true"][:, 0], cop, atol=1e-12)


def test_simconfig_gait_preview_is_wired_and_paper_records_unchanged():
    from t2biped.errors import ParameterError
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.loop.config import SimConfig
    from t2biped.records.metrics import summarize
    from t2biped.sim import simulate

    assert "gait_name" not in SimConfig().to_dict() and "preview" not in SimConfig().to_dict()
    with pytest.raises(ParameterError, match="no PID on the walk"):  # t1flc / t2flc walk since issue 22 item 4
        SimConfig(gait_name="preview", controller="pid", process_noise=0, measurement_noise=0)
    with pytest.raises(ParameterError, match="readings"):  # noise is allowed (issue 22): 'model' and 'torque' on the walk
        SimConfig(gait_name="preview", controller="ctc", estimator="none", process_noise_on="state")
    with pytest.raises(ParameterError, match="gait_name"):
        SimConfig(gait_name="kajita")
    c = SimConfig(gait_name="preview", controller="ctc", estimator="none", process_noise=0, measurement_noise=0,
                  plant="mujoco", gait=GaitParams(steps=2))
    assert SimConfig.from_dict(c.to_dict()) == c
    record = simulate(c)
    s = summarize(record)
    assert s["steps_walked"] == 2 and not s["fell"] and not s["tipped"] and s["fall_time"] == -1.0
    for name in ("margin", "zmp_true", "cop", "foot_pitch", "swing_clearance", "step_index"):
        assert name in record
    assert record.meta["walk"]["min_margin_single"] >= 0.02


def test_walk_sweep_command_writes_its_tables(tmp_path):
    from t2biped.cli import main

    out = tmp_path / "ws"
    code = main(["walk-sweep", "--steps", "1", "--step-lengths", "0.06,0.3", "--double-support", "0.25",
                 "--plants", "mujoco", "--out", str(out), "--no-progress"])
    assert code == 0
    text = (out / "gait_sweep.md").read_text()
    assert "1/1" in text and "out of reach" in text
    assert (out / "gait_sweep.png").stat().st_size > 0 and (out / "gait_sweep.csv").is_file()
    with pytest.raises((SystemExit, argparse.ArgumentError)):  # argparse refuses it (status 2 from the script)
        main(["walk-sweep", "--step-lengths", "abc", "--out", str(out)])
