"""Double support on the welded plant (t2biped.plants.rigid_walk): the closed chain,
its forces, the touch-down impact and the exchange."""

from __future__ import annotations

import numpy as np
import pytest
from test_walk_preview import MG, _check_walk, _walker_state

from t2biped.control.whole_body import WholeBodyController
from t2biped.gaits.preview import PreviewGaitParams, plan_preview_walk
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.walk.loop import walk_preview


def test_rigid_double_support_static_forces_closed_form():
    # Standing side by side, half the load on each foot: the constrained
    # dynamics of the welded plant must give back the planned static split
    # F_z = m g / 2 on each foot, each CoP under the CoM, and a ~ 0.
    from t2biped.plants.rigid_walk import RigidWalkPlant

    plan = plan_preview_walk(PreviewGaitParams(steps=1, initial_standing=1.0))
    k = 5
    assert plan.contacts[k].all() and plan.load_share[k] == pytest.approx(0.5)
    qr, _, _ = _walker_state(plan, k)
    plant = RigidWalkPlant(DEFAULT_PARAMS)
    plant.reset(plan)
    plant.q, plant.v = plan.q[k].copy(), np.zeros(6)
    ctrl = WholeBodyController()
    tau = ctrl(qr, np.zeros(9), qr, np.zeros(9), np.zeros(9), np.array([True, True]), 0.5)
    feet = plant._feet(tau)
    np.testing.assert_allclose(feet["fz"], [MG / 2, MG / 2], rtol=1e-9)
    np.testing.assert_allclose(feet["cop"], plan.com[k, 0], atol=1e-9)
    assert np.max(np.abs(feet["a"])) < 1e-8
    np.testing.assert_allclose(ctrl.last_forces[[1, 4]], [MG / 2, MG / 2], rtol=1e-9)


def test_rigid_walks_three_steps_with_closed_chain_and_impacts():
    r = walk_preview(PreviewGaitParams(steps=3), "rigid")
    _check_walk(r, 3)
    s = r.summary
    assert s["max_closure"] <= 1e-6
    for td in s["touchdowns"]:
        assert td["energy_lost"] >= 0
        assert td["landing_speed_after"] < 1e-12
        assert td["normal_impulses_ok"]
        # angular momentum about the landing point changes by exactly the
        # impulse moments about it (the landing couple and the stance impulse)
        assert td["momentum_change"] == pytest.approx(td["stance_impulse_moment"] + td["landing_impulse_moment"],
                                                      abs=1e-12)
        assert abs(td["landing_height"]) < 1e-4 and abs(td["landing_pitch"]) < 2e-3
