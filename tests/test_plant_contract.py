"""The plant contract, run against every plant of the registry (t2biped.loop.registry.PLANT_KINDS).

What the loop relies on, whatever the plant: built from a configuration by
``from_config``; ``reset``/``x`` round-trip; one ``step`` per sample for the
batch, with run b's numbers independent of the batch and inactive runs left
alone; ``kick`` adds to the state; ``exchange`` returns one entry per run;
the capabilities of the registry entry agree with what the plant reports.
Independent truth: the two plants' first hold from the same state and torque
(the welded model's ABA against MuJoCo's contacts) agree to the contact
model's accuracy.
"""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.control.joint import feedforward_torques
from t2biped.gaits.paper_step import plan_step
from t2biped.loop.build import make_plant
from t2biped.loop.config import SimConfig
from t2biped.loop.registry import PLANT_KINDS, plant_kind, resolve
from t2biped.plants.plant import Exchange, Plant, PlantStep
from t2biped.robot.model import stance_model

B = 3
K0 = 8  # mid single support


@pytest.fixture(scope="module")
def setup():
    model = stance_model()
    plan = plan_step()
    ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    return model, plan, ff


def _plant(name: str, model, n: int = B) -> Plant:
    return make_plant(SimConfig(plant=name), model, n, seeds=range(n))


def _x0(plan, n: int = B) -> np.ndarray:
    return np.repeat(np.concatenate([plan.q[K0], plan.qd[K0]])[None], n, axis=0)


@pytest.mark.parametrize("name", PLANT_KINDS)
def test_from_config_reset_and_state(name, setup):
    model, plan, _ = setup
    plant = _plant(name, model)
    assert isinstance(plant, Plant) and isinstance(plant, resolve(PLANT_KINDS[name].factory))
    x0 = _x0(plan)
    plant.reset(x0)
    assert np.array_equal(plant.x, x0)
    x = plant.x
    x[0, 0] += 1.0  # a copy: the plant's state is its own
    assert np.array_equal(plant.x, x0)


@pytest.mark.parametrize("name", PLANT_KINDS)
def test_step_is_batch_invariant_and_leaves_inactive_runs(name, setup):
    model, plan, ff = setup
    batch, single = _plant(name, model), _plant(name, model, 1)
    x0 = _x0(plan)
    batch.reset(x0)
    single.reset(x0[:1])
    held = batch.x[1]
    active = np.array([True, False, True])
    for k in range(K0, K0 + 3):
        out = batch.step(np.repeat(ff[k][None], B, axis=0), active)
        ref = single.step(ff[k][None])
        assert isinstance(out, PlantStep) and out.x.shape == (B, 12)
        for field in ("x", "acceleration", "cop", "ground_force", "foot_pose"):
            a = getattr(out, field)
            assert np.array_equal(a[0], a[2]) and np.array_equal(a[0], getattr(ref, field)[0]), field
        assert np.array_equal(batch.x[1], held) and not out.fallen[1]
        assert not out.fallen[0]


@pytest.mark.parametrize("name", PLANT_KINDS)
def test_kick_adds_to_the_state(name, setup):
    model, plan, _ = setup
    plant = _plant(name, model)
    x0 = _x0(plan)
    plant.reset(x0)
    dx = np.arange(B * 12.0).reshape(B, 12) * 1e-4
    plant.kick(dx)
    np.testing.assert_allclose(plant.x, x0 + dx, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", PLANT_KINDS)
def test_exchange_reports_one_entry_per_run(name, setup):
    model, plan, ff = setup
    plant = _plant(name, model)
    x_end = np.repeat(np.concatenate([plan.q[-1], plan.qd[-1]])[None], B, axis=0)
    plant.reset(x_end)
    ex = plant.exchange(np.array([True, True, False]))
    assert isinstance(ex, Exchange)
    assert ex.stance_x.shape == (B,) and np.isfinite(ex.stance_x[:2]).all()
    assert ex.qd_jump.shape == (B, 6) and ex.landing_height.shape == (B,)
    assert ex.stance_x[0] > 0.05  # the support moved forward to the landing foot (0.1 m steps)
    assert np.array_equal(plant.x[2], x_end[2])  # a masked run is not exchanged
    assert not np.array_equal(plant.x[0], x_end[0])


@pytest.mark.parametrize("name", PLANT_KINDS)
def test_capabilities_match_what_the_plant_reports(name, setup):
    """A plant whose tip is not a fall (a contact plant) measures its ZMP and its support;
    the welded plant's ZMP never leaves the model (it is computed, not measured)."""
    model, plan, ff = setup
    plant = _plant(name, model)
    plant.reset(_x0(plan))
    out = plant.step(np.repeat(ff[K0][None], B, axis=0))
    kind = plant_kind(name)
    if not kind.tip_is_fall:
        assert out.support is not None and np.isfinite(out.support).all()
        assert out.zmp is not None and (out.support[:, 0] <= out.zmp[:, 0]).all() \
            and (out.zmp[:, 0] <= out.support[:, 1]).all()
    if not kind.model_error:
        with pytest.raises(ValueError, match="model_error"):
            SimConfig(plant=name, model_error=0.1)


def test_the_plants_agree_on_one_hold(setup):
    """Second method: the welded model (Pinocchio ABA, DP5) and MuJoCo's contact (Euler at 0.5 ms,
    soft contact) from the same state and torque: angles to 1e-3 rad, rates to 0.1 rad/s, the CoP
    to 2 mm (the contact model's own accuracy, DESIGN.md)."""
    model, plan, ff = setup
    outs = {}
    for name in PLANT_KINDS:
        plant = _plant(name, model, 1)
        plant.reset(_x0(plan, 1))
        outs[name] = plant.step(ff[K0][None])
    rigid, mujoco = outs["rigid"], outs["mujoco"]
    np.testing.assert_allclose(mujoco.x[0, :6], rigid.x[0, :6], rtol=0, atol=1e-3)
    np.testing.assert_allclose(mujoco.x[0, 6:], rigid.x[0, 6:], rtol=0, atol=0.1)
    assert abs(mujoco.zmp[0, 0] - rigid.zmp[0, 0]) < 2e-3
