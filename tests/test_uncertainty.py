"""Model uncertainty: perturbed plants drawn from a run's seed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.robot.model import stance_model
from t2biped.robot.params import BipedParams
from t2biped.robot.uncertainty import perturb_params, perturbation_factors, plant_params_for_seed

NOMINAL = BipedParams()
INERTIAL = [f"{link}_{q}" for link in ("trunk", "thigh", "shank", "foot") for q in ("mass", "inertia")]
COMS = ["trunk_com_fraction", "thigh_com_fraction", "shank_com_fraction", "foot_com_x"]


def test_zero_width_and_no_payload_is_the_nominal_plant():
    for seed in (0, 1, 12345):
        assert plant_params_for_seed(NOMINAL, 0.0, 0.0, seed) == NOMINAL
    custom = NOMINAL.replace(trunk_mass=0.9, thigh_com_fraction=0.37)
    assert perturb_params(custom, 0.0, np.random.default_rng(3)) == custom


def test_factors_lie_in_range_and_are_independent_per_field():
    e = 0.2
    ratios = []
    for seed in range(200):
        p = plant_params_for_seed(NOMINAL, e, 0.0, seed)
        r = [getattr(p, name) / getattr(NOMINAL, name) for name in INERTIAL + COMS]
        ratios.append(r)
        # Everything else is untouched.
        for f in dataclasses.fields(BipedParams):
            if f.name not in INERTIAL + COMS:
                assert getattr(p, f.name) == getattr(NOMINAL, f.name), f.name
    ratios = np.array(ratios)
    assert ratios.min() >= 1 - e and ratios.max() < 1 + e
    # Spread over the whole range, not a constant or one shared factor.
    assert ratios.min() < 1 - 0.9 * e and ratios.max() > 1 + 0.9 * e
    # Uniform on [1-e, 1+e]: mean 1, variance e^2/3 (200 samples: loose bounds).
    np.testing.assert_allclose(ratios.mean(axis=0), 1.0, atol=0.05)
    np.testing.assert_allclose(ratios.var(axis=0), e**2 / 3, rtol=0.35)
    corr = np.corrcoef(ratios.T)
    assert np.abs(corr[~np.eye(12, dtype=bool)]).max() < 0.3


def test_order_of_draws_is_documented_one():
    # One rng.random(12), row-major (trunk, thigh, shank, foot) x (mass, inertia, com).
    e = 0.3
    u = np.random.default_rng(np.random.SeedSequence(7).spawn(3)[2]).random(12).reshape(4, 3)
    p = plant_params_for_seed(NOMINAL, e, 0.0, 7)
    f = 1 + e * (2 * u - 1)
    assert p.thigh_inertia == NOMINAL.thigh_inertia * f[1, 1]
    assert p.foot_com_x == NOMINAL.foot_com_x * f[3, 2]
    assert p.trunk_mass == NOMINAL.trunk_mass * f[0, 0]
    np.testing.assert_array_equal(perturbation_factors(e, np.random.default_rng(
        np.random.SeedSequence(7).spawn(3)[2])), f)


def test_same_seed_same_plant_other_seed_other_plant():
    a = plant_params_for_seed(NOMINAL, 0.1, 0.05, 42)
    assert a == plant_params_for_seed(NOMINAL, 0.1, 0.05, 42)
    assert a != plant_params_for_seed(NOMINAL, 0.1, 0.05, 43)


def test_common_random_numbers_across_model_error():
    # The same seed moves along one ray: (f - 1) / e is the same for every e.
    p1 = plant_params_for_seed(NOMINAL, 0.1, 0.0, 5)
    p2 = plant_params_for_seed(NOMINAL, 0.3, 0.0, 5)
    for name in INERTIAL:
        r1 = (getattr(p1, name) / getattr(NOMINAL, name) - 1) / 0.1
        r2 = (getattr(p2, name) / getattr(NOMINAL, name) - 1) / 0.3
        assert r1 == pytest.approx(r2, rel=1e-9)


def test_plant_stream_is_a_third_child_beside_the_loop_streams():
    for seed in (0, 1, 99, 2**40):
        two = np.random.SeedSequence(seed).spawn(2)
        three = np.random.SeedSequence(seed).spawn(3)
        for a, b in zip(two, three[:2]):
            assert a.spawn_key == b.spawn_key
            np.testing.assert_array_equal(np.random.default_rng(a).random(20), np.random.default_rng(b).random(20))
        # The plant stream is none of the loop's streams.
        plant = np.random.default_rng(three[2]).random(20)
        for a in two:
            assert not np.array_equal(np.random.default_rng(a).random(20), plant)


def test_payload_adds_its_mass_at_the_trunk_com():
    payload = 0.25
    p = plant_params_for_seed(NOMINAL, 0.0, payload, 0)
    assert p.total_mass == pytest.approx(NOMINAL.total_mass + payload, abs=1e-15)
    assert p.trunk_mass == pytest.approx(NOMINAL.trunk_mass + payload, abs=1e-15)
    assert p.trunk_inertia == NOMINAL.trunk_inertia
    assert p.trunk_com_fraction == NOMINAL.trunk_com_fraction
    # With a model error the payload is added after the factors (not scaled).
    q0 = plant_params_for_seed(NOMINAL, 0.2, 0.0, 11)
    q1 = plant_params_for_seed(NOMINAL, 0.2, payload, 11)
    assert q1.total_mass == pytest.approx(q0.total_mass + payload, abs=1e-15)
    assert q1.trunk_com_fraction == q0.trunk_com_fraction


def test_the_pinocchio_model_carries_the_perturbed_inertias():
    p = plant_params_for_seed(NOMINAL, 0.25, 0.1, 3)
    model = stance_model(p)
    # The welded stance foot is merged into the universe's inertia.
    assert sum(I.mass for I in model.inertias) == pytest.approx(p.total_mass, rel=1e-12)
    trunk = model.inertias[model.getJointId("stance_hip")]
    assert trunk.mass == pytest.approx(p.trunk_mass, rel=1e-12)
    assert trunk.lever[2] == pytest.approx(p.trunk_com_fraction * p.trunk_length, rel=1e-12)
    assert trunk.inertia[1, 1] == pytest.approx(p.trunk_inertia, rel=1e-12)
    shank = model.inertias[model.getJointId("stance_ankle")]  # reversed: frame at the ankle
    assert shank.mass == pytest.approx(p.shank_mass, rel=1e-12)
    assert shank.lever[2] == pytest.approx((1 - p.shank_com_fraction) * p.shank_length, rel=1e-12)
    swing_thigh = model.inertias[model.getJointId("swing_hip")]
    assert swing_thigh.mass == pytest.approx(p.thigh_mass, rel=1e-12)
    assert swing_thigh.lever[2] == pytest.approx(-p.thigh_com_fraction * p.thigh_length, rel=1e-12)
    swing_foot = model.inertias[model.getJointId("swing_ankle")]
    assert swing_foot.mass == pytest.approx(p.foot_mass, rel=1e-12)
    assert swing_foot.lever[0] == pytest.approx(p.foot_com_x, rel=1e-12)
    # ... and differs from the nominal model.
    assert trunk.mass != pytest.approx(NOMINAL.trunk_mass, rel=1e-6)


def test_com_fractions_are_clipped_into_their_range():
    p = NOMINAL.replace(trunk_com_fraction=0.95)
    got = [perturb_params(p, 0.5, np.random.default_rng(s)).trunk_com_fraction for s in range(50)]
    assert max(got) == 1.0 and min(got) >= 0.95 * 0.5


@pytest.mark.parametrize("kwargs, message", [
    ({"model_error": -0.1}, r"model_error must lie in \[0, 1\)"),
    ({"model_error": 1.0}, r"model_error must lie in \[0, 1\)"),
    ({"model_error": float("nan")}, r"model_error must lie"),
    ({"model_error": "0.1"}, r"model_error must be a number"),
    ({"payload": -0.01}, r"payload must be a finite mass"),
    ({"payload": float("inf")}, r"payload must be a finite mass"),
    ({"seed": -1}, r"seed must be a non-negative integer"),
    ({"seed": 1.5}, r"seed must be a non-negative integer"),
])
def test_bad_inputs_name_the_argument(kwargs, message):
    args = {"params": NOMINAL, "model_error": 0.1, "payload": 0.0, "seed": 0} | kwargs
    with pytest.raises(ParameterError, match=message):
        plant_params_for_seed(**args)


def test_bad_params_and_rng_types():
    with pytest.raises(ParameterError, match="params must be a BipedParams"):
        perturb_params({"trunk_mass": 1.0}, 0.1, np.random.default_rng(0))
    with pytest.raises(ParameterError, match="rng must be a numpy.random.Generator"):
        perturb_params(NOMINAL, 0.1, np.random.RandomState(0))
