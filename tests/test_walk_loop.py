"""Many steps through the loop: support exchange on both plants, estimators carried across.

Checks against independent truth: the exchange applied to the saved record
(Pinocchio impulse dynamics via t2biped.dynamics.exchange), a filter carried across an
exchange against one started fresh on the relabelled estimate, Pinocchio FK
for the re-rooted MuJoCo state.
"""

import mujoco
import numpy as np
import pytest

from t2biped import estimation
from t2biped.dynamics.exchange import exchange_jacobian, impact_map, mirror_state
from t2biped.dynamics.process import BipedProcess
from t2biped.dynamics.touchdown import touchdown_map
from t2biped.gaits.paper_step import GaitParams, plan_step
from t2biped.sim import SimConfig, simulate, simulate_many, summarize

STEPS = GaitParams(steps=3)


@pytest.fixture(scope="module")
def walk():
    return simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0, gait=STEPS), 0)


def test_walk_record_marks_steps_and_touchdowns(walk):
    n = 40
    assert walk.n_samples == 3 * n + 1
    np.testing.assert_array_equal(walk["step_index"], np.minimum(np.arange(walk.n_samples) // n, 2))
    assert walk.meta["touchdown_samples"] == [40, 80]
    # the stance ankle moves forward by the landing ankle's x, about one step length
    x = walk["stance_ankle_x"]
    assert np.all(x[:40] == 0) and np.all(np.diff(x) >= 0)
    assert x[40] == pytest.approx(0.1, abs=5e-3) and x[80] == pytest.approx(0.2, abs=1e-2)
    s = summarize(walk)
    assert len(s["impact_energy_loss"]) == 2 and all(e >= -1e-12 for e in s["impact_energy_loss"])
    assert len(s["mzsm_per_step"]) == 3


def test_exchange_in_the_record_is_the_touchdown_map_of_the_pre_impact_state(walk):
    # the state before touch-down is the plant flow of sample 39's hold; re-run that hold
    # (the foot put flat on the floor, then the impact: t2biped.dynamics.touchdown.touchdown_map)
    config = SimConfig(preset="calibrated", process_noise=0, measurement_noise=0, gait=STEPS)
    f = BipedProcess(dt=config.gait.dt, substeps=config.plant_substeps)
    x_pre = f(walk["x_true"][39], walk["tau"][39])
    td = touchdown_map(x_pre, config.biped, config.impact_support)
    res = td.impact
    np.testing.assert_allclose(walk["x_true"][40], res.x_post, atol=1e-12)
    assert walk.meta["impact_energy_loss"][0] == pytest.approx(res.energy_lost, abs=1e-15)
    assert walk.meta["touchdown_landing"][0] == pytest.approx([td.landing_height, td.landing_pitch], abs=1e-15)
    # the foot the impact acted on was flat on the floor; without that the map differs by the projection
    assert res.landing_height < 1e-12 and td.landing_height > 5e-4
    assert np.max(np.abs(impact_map(x_pre, config.biped, config.impact_support).x_post - res.x_post)) > 1e-3


def test_single_step_default_is_unchanged_by_the_walk_machinery():
    one = simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0), 0)
    assert summarize(one)["steps_walked"] == 1 and one.meta["touchdown_samples"] == []
    assert round(summarize(one)["mzsm"], 4) == 0.0293


def test_the_paper_gait_tips_after_the_first_touchdown_noise_free(walk):
    # Measured, not wished: the fuzzy trunk reference jumps at the exchange
    # (its rule base is not periodic), and computed torque's correction puts
    # the ZMP behind the new heel at the first sample of step 1.
    s = summarize(walk)
    assert s["tipped"] and s["first_tip_sample"] == 40 and s["steps_walked"] == 1
    assert walk["margin"][:40].min() > 0


def test_stop_at_tip_ends_the_walk_at_the_tip():
    config = SimConfig(preset="calibrated", process_noise=0, measurement_noise=0, gait=STEPS, stop_at_tip=True)
    rec = simulate(config, 0)
    assert rec.n_samples == 41 and rec.meta["stopped_at_tip"]
    assert summarize(rec)["steps_walked"] == 1 and summarize(rec)["fell"]


@pytest.mark.parametrize("estimator", ["srukf", "ukf", "ekf"])
def test_filter_carried_across_an_exchange_equals_one_started_fresh(estimator):
    f = BipedProcess()
    one = plan_step()
    x = np.concatenate([one.q[-1], one.qd[-1]])
    rng = np.random.default_rng(3)
    P0 = np.diag(rng.uniform(1e-6, 1e-4, 12))
    Q, R = 1e-6 * np.eye(12), 1e-4 * np.eye(12)
    cls = {"srukf": estimation.SRUKF, "ukf": estimation.UKF, "ekf": estimation.EKF}[estimator]
    extra = {"F_jac": f.state_jacobian, "H_jac": lambda x: np.eye(12)} if estimator == "ekf" else {}

    def g(state):
        return impact_map(state).x_post

    carried = cls(f, lambda X: X, Q, R, x, P0, **extra)
    J = exchange_jacobian(x)
    carried.relabel(g, J)
    fresh = cls(f, lambda X: X, Q, R, g(x), J @ P0 @ J.T, **extra)
    np.testing.assert_allclose(carried.x, fresh.x, atol=1e-15)
    np.testing.assert_allclose(carried.P, fresh.P, atol=1e-15)
    tau = np.zeros(6)
    for k in range(3):
        y = fresh.x + rng.standard_normal(12) * 1e-2
        for flt in (carried, fresh):
            flt.predict(tau)
            flt.update(y)
        np.testing.assert_allclose(carried.x, fresh.x, atol=1e-10)
        np.testing.assert_allclose(carried.P, fresh.P, atol=1e-12)
    if estimator == "srukf":
        S = carried.sqrtP
        assert np.allclose(S, np.tril(S)) and np.all(np.diag(S) >= 0)


def test_particle_filter_maps_every_particle():
    f = BipedProcess()
    one = plan_step()
    x = np.concatenate([one.q[-1], one.qd[-1]])
    pf = estimation.ParticleFilter(f, lambda X: X, 1e-6 * np.eye(12), 1e-4 * np.eye(12), x, 1e-8 * np.eye(12),
                                   n_particles=20, seed=1)
    before = pf.particles.copy()
    pf.relabel(lambda s: mirror_state(s), np.eye(12))
    np.testing.assert_allclose(pf.particles, mirror_state(before), atol=0)


def test_walks_are_the_same_alone_and_in_lockstep():
    config = SimConfig(preset="calibrated", process_noise_on="torque", gait=STEPS)
    batch = simulate_many(config, [0, 4])
    for seed, rec in zip([0, 4], batch):
        alone = simulate(config, seed)
        for name in alone.names:
            np.testing.assert_array_equal(rec[name], alone[name], err_msg=name)
        assert rec.meta == alone.meta


def test_mujoco_re_rooting_keeps_every_body_where_it_was():
    from t2biped.plants.mujoco import MujocoPlant

    one = plan_step()
    plant = MujocoPlant(n_runs=1)
    x = np.concatenate([one.q[-1], one.qd[-1] + 0.05])
    plant.reset(x[None])
    m, d = plant.model, plant.datas[0]
    mujoco.mj_forward(m, d)
    # body CoMs (xipos): the frames of a reversed chain sit at the other joint
    positions = {m.body(i).name: d.xipos[i][[0, 2]].copy() for i in range(1, m.nbody)}
    def com_velocity(name):
        v = np.zeros(6)  # (angular, linear) at the body CoM, world axes
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY,
                                 m.body(name).id, v, 0)
        return v[[1, 3, 5]].copy()

    lin = {name: com_velocity(name) for name in ("trunk", "stance_thigh", "swing_thigh")}
    ex = plant.exchange(np.array([True]))
    mujoco.mj_forward(m, d)
    swap = {"stance_foot": "swing_foot", "stance_shank": "swing_shank", "stance_thigh": "swing_thigh",
            "swing_thigh": "stance_thigh", "swing_shank": "stance_shank", "swing_foot": "stance_foot",
            "trunk": "trunk"}
    for name, before in positions.items():
        np.testing.assert_allclose(d.xipos[m.body(swap[name]).id][[0, 2]], before, atol=1e-12, err_msg=name)
    for name in ("trunk", "stance_thigh", "swing_thigh"):
        np.testing.assert_allclose(com_velocity(swap[name]), lin[name], atol=1e-10, err_msg=name)
    assert ex.stance_x[0] == pytest.approx(0.1, abs=1e-9)  # the landing ankle of the planned step
    np.testing.assert_allclose(plant.x[0], mirror_state(x), atol=0)


def test_a_walk_on_mujoco_records_the_exchange():
    rec = simulate(SimConfig(preset="calibrated", process_noise=0, measurement_noise=0, gait=STEPS,
                             plant="mujoco"), 0)
    assert rec.meta["touchdown_samples"] and rec.meta["touchdown_samples"][0] == 40
    assert rec["stance_ankle_x"][40] == pytest.approx(0.1, abs=0.01)
    assert summarize(rec)["impact_energy_loss"] == []  # the contacts did the impact


def test_replay_of_a_walk_moves_forward_with_the_stance_foot(walk, tmp_path):
    from t2biped.robot.model import landmarks, stance_model
    from t2biped.viz import export_html
    from t2biped.viz.record import prepare_run
    from t2biped.viz.scene import _Geometry

    run = prepare_run(walk)
    gm = _Geometry(run)
    model = stance_model()
    data = model.createData()
    for k in (10, 39, 40, 41, 100):
        hip = landmarks(model, data, walk["x_true"][k, :6])["hip"]
        np.testing.assert_allclose(gm.true["trunk"][k][0, 3], hip[0] + walk["stance_ankle_x"][k], atol=1e-9)
    # the walk goes forward: the hip's world x never jumps back at an exchange by more than the
    # few mm the non-flat landing foot costs
    x = gm.true["trunk"][:, 0, 3]
    assert x[-1] > 0.2 and np.min(np.diff(x)) > -0.01
    page = export_html(walk, tmp_path / "walk.html")
    assert page.stat().st_size > 10_000


def test_a_pulling_touch_down_is_in_the_record():
    """The rigid plant's touch-down that would pull (a rising heel) records the impulses it did not
    apply, one pair per touch-down; the plant's own Touchdown says the same."""
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig, simulate

    record = simulate(SimConfig(process_noise=0.0, measurement_noise=0.0, gait=GaitParams(steps=3)), 0)
    pulls = record.meta["touchdown_pull_impulse"]
    assert len(pulls) == len(record.meta["touchdown_samples"]) == len(record.meta["impact_energy_loss"])
    for pair in pulls:
        assert len(pair) == 2 and all(np.isfinite(pair))
    assert min(min(p) for p in pulls) < 0  # the paper gait's rising heel: documented in docs/results.md
