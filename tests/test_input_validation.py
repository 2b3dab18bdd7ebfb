"""Invalid values get an error naming the input, never NaN or a foreign
error: km_cos with huge firings, BipedParams pair fields, the particle
filter's seed, a data of another model, and impossible URDF values."""

from __future__ import annotations

import itertools
import warnings
from dataclasses import fields

import numpy as np
import pinocchio as pin
import pytest

from t2biped.errors import ParameterError, ShapeError, URDFError
from t2biped.fuzzy import km_cos, weighted_average
from t2biped.robot.model import (check_data, forward_dynamics, frame_position, landmarks, load_urdf,
                           mass_matrix, total_com)
from t2biped.robot.params import BipedParams
from t2biped.robot.urdf import generate
from t2biped.robot.zmp import ground_wrench, zmp, zmp_from_rnea, zmp_link_sum


# --- 10. km_cos: firing strengths are scale-invariant ------------------------------------

def brute_force_cos(fl, fu, cl, cr) -> tuple[float, float]:
    """min / max over every vertex of the firing box (2**M of them), exactly as eq. 28-30."""
    m = len(fl)
    lows, highs = [], []
    for choice in itertools.product((0, 1), repeat=m):
        f = np.where(np.array(choice, bool), fu, fl)
        if f.sum() > 0:
            lows.append(float(f @ cl / f.sum()))
            highs.append(float(f @ cr / f.sum()))
    return min(lows), max(highs)


@pytest.fixture
def rule_base(rng):
    m = 7
    fu = rng.uniform(0.1, 1.0, m)
    fl = fu * rng.uniform(0.0, 1.0, m)
    c = np.sort(rng.normal(0.0, 1.0, m))
    w = rng.uniform(0.0, 0.2, m)
    return fl, fu, c - w, c + w


@pytest.mark.parametrize("scale", [1e308 / 1.0, 1e300, 2.0 ** 600, 1.0, 1e-300, 2.0 ** -1060])
@pytest.mark.parametrize("method", ["exact", "km", "ekm"])
def test_km_cos_is_scale_invariant_in_the_firings(rule_base, scale, method):
    fl, fu, cl, cr = rule_base
    expected = brute_force_cos(fl, fu, cl, cr)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow/invalid RuntimeWarning
        got = km_cos(fl * scale, fu * scale, cl, cr, method=method)
    tol = 1e-9 if scale >= 1e-300 else 1e-3  # subnormal inputs are themselves rounded
    assert np.allclose(got, expected, rtol=tol, atol=tol)


def test_km_cos_near_the_float_limit_matches_the_unscaled_result(rule_base):
    fl, fu, cl, cr = rule_base
    top = np.finfo(float).max
    fu_big = fu / fu.max() * top  # the largest firing is the largest float
    fl_big = fl / fu.max() * top
    yl, yr = km_cos(fl_big, fu_big, cl, cr)
    assert np.isfinite([yl, yr]).all()
    assert np.allclose([yl, yr], km_cos(fl / fu.max(), fu / fu.max(), cl, cr), rtol=1e-12)


def test_km_cos_rescales_each_rule_base_of_a_batch(rule_base):
    fl, fu, cl, cr = rule_base
    scales = np.array([1e308, 1.0, 1e-200])[:, None]
    yl, yr = km_cos(fl * scales, fu * scales, cl, cr)
    ref = km_cos(fl, fu, cl, cr)
    assert np.allclose(yl, ref[0], rtol=1e-12) and np.allclose(yr, ref[1], rtol=1e-12)


def test_km_cos_is_bit_identical_when_no_rescaling_is_needed(rule_base):
    fl, fu, cl, cr = rule_base
    # Multiplying by a power of two is exact: results must not change by one ulp.
    assert km_cos(fl, fu, cl, cr) == km_cos(fl * 2.0 ** 40, fu * 2.0 ** 40, cl, cr)


def test_huge_centroids_do_not_overflow(rule_base):
    fl, fu, cl, cr = rule_base
    s = 1e307
    got = km_cos(fl, fu, cl * s, cr * s)
    assert np.isfinite(got).all()
    assert np.allclose(got, np.array(brute_force_cos(fl, fu, cl, cr)) * s, rtol=1e-9)


def test_weighted_average_is_scale_invariant(rule_base):
    _, fu, cl, _ = rule_base
    ref = float(fu @ cl / fu.sum())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for scale in (1e308, 1e-300, 1.0):
            assert weighted_average(fu * scale, cl) == pytest.approx(ref, rel=1e-12)
        assert weighted_average(fu, cl * 1e307) == pytest.approx(ref * 1e307, rel=1e-12)


# --- 11. BipedParams: every tuple-valued field ----------------------------------------------

PAIR_FIELDS = [f.name for f in fields(BipedParams) if isinstance(f.default, tuple)]


def test_pair_fields_are_found():
    assert set(PAIR_FIELDS) == {"hip_limits", "knee_limits", "ankle_limits"}


@pytest.mark.parametrize("field", PAIR_FIELDS)
@pytest.mark.parametrize("value", [(0.0,), (), (-1.0, 0.0, 1.0), 0.5, "ab", None, (0.0, "x"),
                                   (0.0, float("nan")), (1.0, -1.0)])
def test_bad_pair_fields_raise_parameter_error_naming_the_field(field, value):
    with pytest.raises(ParameterError, match=rf"BipedParams\.{field}"):
        BipedParams(**{field: value})


@pytest.mark.parametrize("field", PAIR_FIELDS)
def test_pair_fields_accept_lists_and_stay_hashable(field):
    p = BipedParams(**{field: [-0.5, 0.5]})
    assert getattr(p, field) == (-0.5, 0.5) and hash(p) == hash(BipedParams(**{field: (-0.5, 0.5)}))


@pytest.mark.parametrize("field", ["trunk_mass", "gravity", "foot_com_x"])
def test_scalar_fields_refuse_tuples(field):
    with pytest.raises(ParameterError, match=rf"BipedParams\.{field} must be a number"):
        BipedParams(**{field: (1.0, 2.0)})


# --- 12. ParticleFilter seed ----------------------------------------------------------------

def _pf(seed):
    from t2biped.estimation.pf import ParticleFilter

    return ParticleFilter(lambda x, u: x, lambda x: x, np.eye(2) * 1e-3, np.eye(2) * 1e-2,
                          np.zeros(2), np.eye(2), n_particles=10, seed=seed)


@pytest.mark.parametrize("seed", [-1, "abc", 1.5, True, [1, 2], object()])
def test_bad_seed_raises_parameter_error_naming_seed(seed):
    with pytest.raises(ParameterError, match="seed"):
        _pf(seed)


@pytest.mark.parametrize("seed", [0, 2**70, np.int64(3), None, np.random.default_rng(1),
                                  np.random.SeedSequence(4), np.random.PCG64(5)])
def test_good_seeds(seed):
    assert isinstance(_pf(seed).rng, np.random.Generator)


def test_same_int_seed_same_particles():
    assert np.array_equal(_pf(7).particles, _pf(7).particles)


# --- 13. data of another model ---------------------------------------------------------------

ZMP_FUNCTIONS = [zmp, zmp_link_sum, zmp_from_rnea, ground_wrench]


@pytest.mark.parametrize("fn", ZMP_FUNCTIONS, ids=lambda f: f.__name__)
def test_zmp_with_data_of_another_model_names_data(fn, stance, floating):
    model, _ = stance
    _, other_data = floating
    q = np.array([0.05, -0.3, 0.25, -0.3, 0.6, -0.3])
    with pytest.raises(ShapeError, match=r"data does not belong to model"):
        fn(model, other_data, q, np.zeros(6), np.zeros(6))
    # and the other way round (9 DoF model, 6 DoF data)
    fmodel, _ = floating
    with pytest.raises(ShapeError, match="data"):
        fn(fmodel, stance[1], np.zeros(9), np.zeros(9), np.zeros(9))


def test_same_structure_but_other_joint_types_names_data(stance):
    model, _ = stance
    # Same joint count and nv, different joint types: Pinocchio's boost::bad_get.
    twin = pin.Model()
    parent = 0
    for j in range(model.njoints - 1):
        parent = twin.addJoint(parent, pin.JointModelPX(), pin.SE3.Identity(), f"j{j}")
        twin.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    for _ in range(model.nframes - twin.nframes):
        twin.addFrame(pin.Frame(f"f{_}", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ShapeError, match="data"):
        zmp(model, twin.createData(), np.zeros(6), np.zeros(6), np.zeros(6))


@pytest.mark.parametrize("call", [
    lambda m, d: mass_matrix(m, d, np.zeros(m.nq)),
    lambda m, d: forward_dynamics(m, d, np.zeros(m.nq), np.zeros(m.nv), np.zeros(m.nv)),
    lambda m, d: total_com(m, d, np.zeros(m.nq)),
    lambda m, d: frame_position(m, d, np.zeros(m.nq), "trunk"),
    lambda m, d: landmarks(m, d, np.zeros(m.nq)),
])
def test_model_functions_check_data_too(call, stance, floating):
    with pytest.raises(ShapeError, match="data"):
        call(stance[0], floating[1])


def test_check_data_refuses_non_data(stance):
    with pytest.raises(ShapeError, match="data must be a pinocchio.Data"):
        check_data(stance[0], {"oMi": []})
    check_data(*stance)  # its own data passes


# --- 14. URDF values -------------------------------------------------------------------------

def _replace_once(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


BASE = generate(root="stance")
FIRST_MASS = 'mass value="0.06"'  # the stance foot's


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "abc", "", "0", "-1", "1 2"])
def test_bad_masses_name_the_link(value, tmp_path):
    text = _replace_once(BASE, FIRST_MASS, f'mass value="{value}"')
    with pytest.raises(URDFError, match=r"link 'stance_foot' <mass"):
        load_urdf(text)
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(URDFError, match=r"bad\.urdf.*link 'stance_foot'"):
        load_urdf(path)


@pytest.mark.parametrize("old, new, message", [
    ('ixx="1e-05"', 'ixx="nan"', "not finite"),
    ('ixx="1e-05"', 'ixx="abc"', "not 1 number"),
    ('ixx="1e-05"', 'ixx="-1"', "positive semi-definite"),
    ('ixy="0"', 'ixy="1"', "positive semi-definite"),
    ('ixx="1e-05"', '', "no 'ixx'"),
])
def test_bad_inertias_name_the_link(old, new, message):
    with pytest.raises(URDFError, match=rf"link 'stance_foot' <inertia>.*{message}"):
        load_urdf(_replace_once(BASE, old, new))


def test_inertial_without_mass_or_inertia():
    foot_inertia = '<inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>'
    with pytest.raises(URDFError, match="'stance_foot' has <inertial> without <inertia>"):
        load_urdf(_replace_once(BASE, foot_inertia, ""))
    with pytest.raises(URDFError, match="'stance_foot' has <inertial> without <mass>"):
        load_urdf(_replace_once(BASE, '<mass value="0.06"/>', ""))


@pytest.mark.parametrize("old, new, where", [
    ('<origin xyz="0.02 0 -0.01"', '<origin xyz="nan 0 -0.01"', "link 'stance_foot' <inertial> <origin>"),
    ('<origin xyz="0.02 0 -0.01" rpy="0 0 0"', '<origin xyz="0.02 0 -0.01" rpy="0 inf 0"',
     "link 'stance_foot' <inertial> <origin> rpy"),
    ('<origin xyz="0 0.04 0.02"', '<origin xyz="0 abc 0.02"', "joint 'stance_sole_fixed' <origin>"),
    ('<origin xyz="0 0.04 0.02"', '<origin xyz="0 0.04"', "not 3 number"),
    ('<axis xyz="0 1 0"/>', '<axis xyz="0 nan 0"/>', "<axis>"),
    ('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>', "<axis xyz> is zero"),
    ('lower="-1"', 'lower="nan"', "<limit> lower"),
])
def test_bad_origins_axes_and_limits_are_named(old, new, where):
    with pytest.raises(URDFError, match=re_escape(where)):
        load_urdf(_replace_once(BASE, old, new))


def re_escape(text: str) -> str:
    import re

    return re.escape(text)


def test_visual_origin_is_checked():
    text = _replace_once(BASE, '<visual>\n      <origin xyz="', '<visual>\n      <origin xyz="nan ')
    with pytest.raises(URDFError, match="<visual> <origin>"):
        load_urdf(text)


def test_binary_and_non_utf8_files_are_urdf_errors(tmp_path):
    binary = tmp_path / "robot.urdf"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(URDFError, match=r"robot\.urdf is not a URDF: not UTF-8"):
        load_urdf(binary)
    latin = tmp_path / "latin.urdf"
    latin.write_bytes("<robot name='r\xe9'><link name='a'/></robot>".encode("latin-1"))
    with pytest.raises(URDFError, match="not UTF-8"):
        load_urdf(latin)
    with pytest.raises(URDFError, match="path or URDF text"):
        load_urdf(b"<robot/>")


def test_valid_urdfs_still_load_with_finite_dynamics(tmp_path):
    model = load_urdf(BASE)
    data = model.createData()
    qdd = forward_dynamics(model, data, np.zeros(6), np.zeros(6), np.zeros(6))
    assert np.isfinite(qdd).all()
    trunk = generate(root="trunk")
    (tmp_path / "t.urdf").write_text(trunk)
    assert load_urdf(tmp_path / "t.urdf").nq == 6
    # a massless link (no <inertial>) is fine
    text = ("<robot name='r'><link name='a'/><link name='b'><inertial><mass value='1'/>"
            "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
            "<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 1 0'/>"
            "<limit lower='-1' upper='1' effort='1' velocity='10'/></joint></robot>")
    assert load_urdf(text).nv == 1
    with pytest.raises(URDFError, match=r"joint 'j' <limit> velocity='inf' is not finite"):
        load_urdf(text.replace("velocity='10'", "velocity='inf'"))
