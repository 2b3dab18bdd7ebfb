"""The preview walk's torque reading and model error (t2biped.walk.readings)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.gaits.preview import PreviewGaitParams
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.walk.loop import walk_preview
from t2biped.walk.readings import plant_robot, walk_run_options, walk_torque_variance
from t2biped.walk.sensing import WalkSensing

G2 = PreviewGaitParams(steps=1)


def test_torque_noise_is_drawn_after_the_measurement_from_the_run_generator():
    """The measurement noise of a torque-reading run is, sample by sample, the run generator's next 14
    normals times the channel stds, then 6 normals go to the torque: the model run's measurement is
    the first 14 of every 14 (it draws no torque), so it stays what it was."""
    sn = WalkSensing()
    std = sn.measurement_std(1e-3)
    r_m = walk_preview(G2, "rigid", measurement_noise=1e-3, estimator="joint-kf", seed=5)
    r_t = walk_preview(G2, "rigid", measurement_noise=1e-3, estimator="joint-kf", seed=5, torque_noise=1e-4)
    r_t2 = walk_preview(G2, "rigid", measurement_noise=1e-3, estimator="joint-kf", seed=5, torque_noise=1e-4)
    for r, per in ((r_m, 14), (r_t, 20)):
        n = len(r.arrays["t"])
        z = np.random.default_rng(5).standard_normal(n * per).reshape(n, per)[:, :14]
        np.testing.assert_allclose(r.arrays["chan_meas"] - r.arrays["chan_true"], z * std, atol=1e-12)
    # the disturbance reaches the plant (the state differs from the sample after the first hold on),
    # and the same seed gives the same numbers
    assert np.array_equal(r_m.arrays["q"][0], r_t.arrays["q"][0])
    n = min(len(r_m.arrays["q"]), len(r_t.arrays["q"]))
    assert n > 2 and not np.allclose(r_m.arrays["q"][2:n], r_t.arrays["q"][2:n], atol=1e-9)
    for k in r_t.arrays:
        np.testing.assert_array_equal(r_t.arrays[k], r_t2.arrays[k])


def test_model_error_builds_the_plant_from_the_perturbed_robot():
    from t2biped.plants.mujoco_walk import MujocoWalkDriver
    from t2biped.robot.uncertainty import plant_params_for_seed

    assert plant_robot(DEFAULT_PARAMS, 0.0, 0.0, 3) is DEFAULT_PARAMS
    pp = plant_robot(DEFAULT_PARAMS, 0.2, 0.0, 3)
    assert pp == plant_params_for_seed(DEFAULT_PARAMS, 0.2, 0.0, 3) and pp != DEFAULT_PARAMS
    ratio = pp.trunk_mass / DEFAULT_PARAMS.trunk_mass
    assert 0.8 <= ratio < 1.2
    # MuJoCo's model is generated from it: its total mass is the perturbed robot's
    for q in (pp, DEFAULT_PARAMS):
        total = q.trunk_mass + 2 * (q.thigh_mass + q.shank_mass + q.foot_mass)
        assert float(np.sum(MujocoWalkDriver(q).plant.model.body_mass)) == pytest.approx(total, rel=1e-9)
    # the walk: the plan (and so its reference) is the nominal one, the plant moves differently
    for plant in ("mujoco", "rigid"):
        a = walk_preview(G2, plant, seed=3)
        b = walk_preview(G2, plant, seed=3, model_error=0.2)
        np.testing.assert_array_equal(a.plan.x, b.plan.x)
        n = min(len(a.arrays["q"]), len(b.arrays["q"]))
        assert n > 2 and not np.allclose(a.arrays["q"][:n], b.arrays["q"][:n], atol=1e-6)


def test_config_takes_the_walk_readings_and_model_error_on_both_plants():
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig

    for plant in ("mujoco", "rigid"):
        c = SimConfig(gait_name="preview", controller="ctc", estimator="srukf", plant=plant, model_error=0.1,
                      process_noise_on="torque", gait=GaitParams(steps=1))
        o = walk_run_options(c)
        assert o["model_error"] == 0.1
    # the default scale: sigma_j T / M_jj is the paper's rate std, M the walker's inertia at the start
    import pinocchio as pin

    from t2biped.control.whole_body import walker_model
    from t2biped.gaits.preview import plan_preview_walk
    plan = plan_preview_walk(c.preview.replace(steps=1), c.biped)
    m = walker_model(c.biped)
    Mjj = np.diag(pin.crba(m, m.createData(), np.concatenate([plan.base[0], plan.q[0]])))[3:]
    np.testing.assert_allclose(np.sqrt(o["torque_noise"]) * 0.025 / Mjj, np.sqrt(1e-3), rtol=1e-12)
    c = SimConfig(gait_name="preview", controller="ctc", estimator="srukf", process_noise_on="torque",
                  process_noise_torque=0.04)
    np.testing.assert_allclose(walk_torque_variance(c), 0.04)
    assert walk_torque_variance(SimConfig(gait_name="preview", controller="ctc")) is None
    assert walk_run_options(SimConfig(gait_name="preview", controller="ctc", filter_process_noise=1e-9)
                            )["sensing"].filter_q == pytest.approx(1e-9)
    # the paper's step keeps its rule: no model error on MuJoCo there
    with pytest.raises(ParameterError, match="model_error"):
        SimConfig(plant="mujoco", model_error=0.1)
    with pytest.raises(ParameterError, match="readings"):
        SimConfig(gait_name="preview", controller="ctc", process_noise_on="state")
    assert math.isfinite(o["model_error"])
