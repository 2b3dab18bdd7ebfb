"""The Figure 2 loop on the MuJoCo contact plant (few seeds: MuJoCo is the slow part)."""

import numpy as np
import pytest

from t2biped.sim import SimConfig, simulate, simulate_many, summarize
from t2biped.robot.zmp import margin


@pytest.fixture(scope="module")
def clean():
    return simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0, plant="mujoco"), 0)


def test_noise_free_walk_on_mujoco_stays_up_with_the_foot_flat(clean):
    s = summarize(clean)
    assert s["completed"] and not s["fell"] and s["fall_time"] == -1.0
    assert s["max_foot_pitch"] < np.radians(1.0)
    assert clean.meta["plant"] == "mujoco"
    for name in ("cop", "foot_pitch", "foot_pose", "heel_contact", "toe_contact", "ground_force"):
        assert name in clean.names


def test_contact_cop_matches_the_welded_zmp_once_the_swing_foot_is_up(clean):
    # From sample 8 the swing foot is clear: one contact, a flat foot, so the
    # contact CoP and the flat-foot ZMP are the same point within a hold;
    # the record holds the CoP at the start of a hold, where the soft contact
    # still lags the torque switch by a few mm (plants.mujoco; measured within
    # the hold to < 0.1 mm in test_plant_mujoco).
    k = slice(8, 37)
    err = np.abs(clean["cop"][k, 0] - clean["zmp_true"][k, 0])
    assert np.median(err) < 5e-3 and err.max() < 15e-3
    heel, toe = clean.meta["heel_x"], clean.meta["toe_x"]
    assert np.all(margin(clean["cop"][k, 0], heel, toe) >= -1e-9)  # a CoP never leaves the sole


def test_rigid_and_mujoco_walks_agree_noise_free(clean):
    rigid = simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0), 0)
    np.testing.assert_allclose(clean["x_true"][:, :6], rigid["x_true"][:, :6], atol=0.05)
    assert abs(summarize(clean)["mzsm"] - summarize(rigid)["mzsm"]) < 5e-3


def test_a_noisy_run_that_tips_falls_and_stops_cleanly():
    rec = simulate(SimConfig(preset="calibrated", plant="mujoco", process_noise_on="state"), 0)
    s = summarize(rec)
    assert s["fell"] and s["physical_fall"] and rec.n_samples < 41
    assert np.all(np.isfinite(rec["x_true"]))


def test_same_seed_same_record_alone_and_in_lockstep_on_mujoco():
    config = SimConfig(preset="calibrated", plant="mujoco", process_noise_on="torque")
    batch = simulate_many(config, [1, 2])
    for seed, rec in zip([1, 2], batch):
        alone = simulate(config, seed)
        for name in alone.names:
            np.testing.assert_array_equal(rec[name], alone[name], err_msg=name)
