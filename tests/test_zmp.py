import numpy as np
import pinocchio as pin
import pytest

from t2biped.errors import ShapeError
from t2biped.robot.model import stance_to_floating, total_com
from t2biped.robot.zmp import margin, mzsm, zmp, zmp_from_rnea, zmp_link_sum

G = 9.81


def random_state(model, rng, lift=0.0):
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    v = rng.normal(size=model.nv)
    a = rng.normal(size=model.nv)
    return q, v, a


@pytest.mark.parametrize("which", ["stance", "floating", "bolt"])
def test_static_zmp_is_com_projection(which, stance, floating, bolt, rng):
    model, data = {"stance": stance, "floating": floating, "bolt": bolt}[which]
    for _ in range(20):
        q, _, _ = random_state(model, rng)
        zero = np.zeros(model.nv)
        _, com = total_com(model, data, q)
        assert np.allclose(zmp(model, data, q, zero, zero), com[:2], atol=1e-12)
        assert np.allclose(zmp_link_sum(model, data, q, zero, zero), com[:2], atol=1e-12)


def point_mass_model(mass=2.0, inertia_y=0.0, lever=(0.0, 0.0, 0.0)):
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    jz = model.addJoint(jx, pin.JointModelPZ(), pin.SE3.Identity(), "z")
    jr = model.addJoint(jz, pin.JointModelRY(), pin.SE3.Identity(), "pitch")
    body = pin.Inertia(mass, np.array(lever), np.diag([inertia_y, inertia_y, inertia_y]))
    model.appendBodyToJoint(jr, body, pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0, 0, -G]), np.zeros(3))
    return model


def test_point_mass_closed_form(rng):
    model = point_mass_model()
    data = model.createData()
    for _ in range(100):
        x, z = rng.uniform(-1, 1), rng.uniform(0.1, 2)
        q = np.array([x, z, rng.uniform(-3, 3)])
        v = rng.normal(size=3)
        xdd, zdd = rng.uniform(-5, 5), rng.uniform(-5, 5)
        a = np.array([xdd, zdd, rng.normal()])
        expected = x - z * xdd / (zdd + G)
        for f in (zmp, zmp_link_sum, zmp_from_rnea):
            p = f(model, data, q, v, a)
            assert p[0] == pytest.approx(expected, abs=1e-12)
            assert p[1] == pytest.approx(0.0, abs=1e-12)


def test_rigid_body_with_inertia_closed_form(rng):
    """One link with offset CoM: x_zmp = [m (zdd_c+g) x_c - m xdd_c z_c - I thdd] / (m (zdd_c+g))."""
    m, inertia, r = 1.3, 0.02, np.array([0.1, 0.0, 0.25])
    model = point_mass_model(m, inertia, r)
    data = model.createData()
    for _ in range(100):
        q = np.array([rng.uniform(-1, 1), rng.uniform(0.3, 1), rng.uniform(-1, 1)])
        v, a = rng.normal(size=3), rng.normal(size=3)
        th, thd, thdd = q[2], v[2], a[2]
        # CoM = (x, z) + R_y(th) r, with R_y(th) [rx, rz] = [rx c + rz s, -rx s + rz c]
        c, s = np.cos(th), np.sin(th)
        xc = q[0] + r[0] * c + r[2] * s
        zc = q[1] - r[0] * s + r[2] * c
        dxc_dth, dzc_dth = -r[0] * s + r[2] * c, -r[0] * c - r[2] * s
        xdd = a[0] + dxc_dth * thdd - (r[0] * c + r[2] * s) * thd**2
        zdd = a[1] + dzc_dth * thdd - (-r[0] * s + r[2] * c) * thd**2
        expected = (m * (zdd + G) * xc - m * xdd * zc - inertia * thdd) / (m * (zdd + G))
        for f in (zmp, zmp_link_sum, zmp_from_rnea):
            assert f(model, data, q, v, a)[0] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("which", ["stance", "floating", "bolt"])
def test_centroidal_equals_link_sum(which, stance, floating, bolt, rng):
    model, data = {"stance": stance, "floating": floating, "bolt": bolt}[which]
    checked = 0
    while checked < 300:
        q, v, a = random_state(model, rng)
        if which != "stance":
            a[:model.nv] *= 0.3  # keep the vertical reaction positive on most draws
        try:
            p = zmp(model, data, q, v, a)
        except ValueError:
            continue
        assert np.allclose(p, zmp_link_sum(model, data, q, v, a), atol=1e-10, rtol=0)
        checked += 1


@pytest.mark.parametrize("which", ["floating", "bolt"])
def test_rnea_ground_reaction_gives_same_zmp(which, floating, bolt, rng):
    model, data = floating if which == "floating" else bolt
    checked = 0
    while checked < 100:
        q, v, a = random_state(model, rng)
        a *= 0.3
        try:
            p = zmp(model, data, q, v, a)
        except ValueError:
            continue
        assert np.allclose(p, zmp_from_rnea(model, data, q, v, a), atol=1e-10, rtol=0)
        checked += 1


def test_stance_and_floating_models_give_the_same_zmp(stance, floating, rng):
    """The stance foot is welded to the world in one model and a moving body in the other."""
    ms, ds = stance
    mf, df = floating
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    trunk = ms.getJointId("stance_hip")
    for _ in range(100):
        q = rng.uniform(-0.5, 0.5, 6)
        v, a = rng.normal(size=6), rng.normal(size=6)
        qf, vf = stance_to_floating(q, v)
        pin.forwardKinematics(ms, ds, q, v, a)
        acc = pin.getClassicalAcceleration(ms, ds, trunk, LWA)
        af = np.concatenate([[acc.linear[0], acc.linear[2], acc.angular[1]],
                             [-a[2], -a[1], -a[0], a[3], a[4], a[5]]])
        assert np.allclose(zmp(ms, ds, q, v, a), zmp(mf, df, qf, vf, af), atol=1e-10)


def test_no_ground_contact_is_an_error():
    model = point_mass_model()
    data = model.createData()
    with pytest.raises(ValueError, match="vertical ground reaction"):
        zmp(model, data, np.array([0, 1, 0]), np.zeros(3), np.array([0, -G - 1, 0]))


def test_margin_and_mzsm():
    heel, toe = -0.03, 0.07
    assert margin(0.0, heel, toe) == pytest.approx(0.03)
    assert margin(0.05, heel, toe) == pytest.approx(0.02)
    assert margin(0.1, heel, toe) == pytest.approx(-0.03)
    assert margin(-0.05, heel, toe) == pytest.approx(-0.02)
    series = np.array([[0.0, 0.05, 0.1], [0.02, 0.02, 0.02]])
    assert np.allclose(mzsm(series, heel, toe), [(0.03 + 0.02 - 0.03) / 3, 0.05])
    assert np.allclose(margin(series, heel, toe), [[0.03, 0.02, -0.03], [0.05, 0.05, 0.05]])
    with pytest.raises(ShapeError):
        mzsm(np.zeros((2, 0)), heel, toe)
    with pytest.raises(ValueError, match="heel"):
        margin(0.0, 0.1, 0.0)
    with pytest.raises(ValueError, match="x_zmp"):
        margin(np.nan, heel, toe)
