import math
from dataclasses import fields

import pytest

from t2biped.errors import ParameterError
from t2biped.robot.params import BipedParams, DEFAULT_PARAMS


def test_table1_values_and_total_mass():
    p = DEFAULT_PARAMS
    assert (p.trunk_length, p.thigh_length, p.shank_length, p.ankle_height) == (0.175, 0.130, 0.130, 0.020)
    assert (p.trunk_mass, p.thigh_mass, p.shank_mass, p.foot_mass) == (1.060, 0.075, 0.075, 0.060)
    assert (p.trunk_inertia, p.thigh_inertia, p.shank_inertia, p.foot_inertia) == (0.01623, 0.00063, 0.00037, 0.00001)
    assert math.isclose(p.total_mass, 1.48, rel_tol=0, abs_tol=1e-12)
    assert math.isclose(p.sole_length, 0.10)


MASS_AND_LENGTH = ["trunk_length", "thigh_length", "shank_length", "ankle_height",
                   "trunk_mass", "thigh_mass", "shank_mass", "foot_mass", "heel_length", "toe_length"]
INERTIAS = ["trunk_inertia", "thigh_inertia", "shank_inertia", "foot_inertia"]


@pytest.mark.parametrize("name", MASS_AND_LENGTH)
@pytest.mark.parametrize("value", [0.0, -0.1])
def test_non_positive_mass_or_length_is_named(name, value):
    with pytest.raises(ParameterError, match=name):
        BipedParams(**{name: value})


@pytest.mark.parametrize("name", INERTIAS)
def test_negative_inertia_is_named(name):
    with pytest.raises(ParameterError, match=name):
        BipedParams(**{name: -1e-6})
    BipedParams(**{name: 0.0})  # zero inertia (a point mass) is allowed


@pytest.mark.parametrize("name", [f.name for f in fields(BipedParams) if not f.name.endswith("_limits")])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_is_named(name, value):
    with pytest.raises(ParameterError, match=name):
        BipedParams(**{name: value})


def test_limits_fraction_and_type_checks():
    with pytest.raises(ParameterError, match="knee_limits"):
        BipedParams(knee_limits=(1.0, 0.0))
    with pytest.raises(ParameterError, match="hip_limits"):
        BipedParams(hip_limits=(0.0, float("nan")))
    with pytest.raises(ParameterError, match="thigh_com_fraction"):
        BipedParams(thigh_com_fraction=1.5)
    with pytest.raises(ParameterError, match="trunk_mass"):
        BipedParams(trunk_mass="heavy")
    with pytest.raises(ParameterError, match="foot_com_x"):
        BipedParams(foot_com_x=0.5)
    assert isinstance(ParameterError("x"), ValueError)


def test_dict_round_trip():
    p = BipedParams(heel_length=0.04, knee_limits=(0.0, 2.0))
    assert BipedParams.from_dict(p.to_dict()) == p
    with pytest.raises(ParameterError, match="wingspan"):
        BipedParams.from_dict({"wingspan": 1.0})
    assert p.replace(trunk_mass=2.0).trunk_mass == 2.0
