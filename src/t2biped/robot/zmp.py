"""Zero-moment point on flat ground z = 0, and the paper's stability margins.

Every function taking ``(model, data, ...)`` checks that ``data`` was made
by ``model.createData()`` (:func:`t2biped.robot.model.check_data`) and raises a
:class:`~t2biped.errors.ShapeError` naming ``data`` otherwise.

Two independent computations of the ZMP of any Pinocchio model:

* :func:`zmp` -- from Pinocchio's centroidal momentum rate. With m the
  mass, c the CoM, P the linear momentum and L_G the angular momentum about
  the CoM, the ground must supply F = dP/dt - m g and, about the world
  origin, M_O = c x dP/dt + dL_G/dt - c x m g. On z = 0, M_O = p x F + (0,
  0, n), so p_x = -M_O,y / F_z and p_y = M_O,x / F_z. With g = -g e_z this
  is the FACTS form x_zmp = c_x - (c_z dP_x/dt + dL_G,y/dt) / (m g + dP_z/dt).
* :func:`zmp_link_sum` -- the paper's eq. (1)-(2), body by body: each
  link's CoM position and classical acceleration and its angular momentum
  rate I w' + w x I w (which in plane motion is I_y Omega''_y).

Bodies the URDF welds to the universe (the stance foot of the stance-rooted
model, the root link of any fixed-base model) live in ``model.inertias[0]``
and are left out of Pinocchio's centroidal quantities; both functions add
them back as static masses.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ShapeError
from .model import as_vector, call_checked


def ground_point(force: np.ndarray, moment: np.ndarray) -> np.ndarray | None:
    """(x, y) on z = 0 where the ground wrench (force, moment about O) has no
    tangential moment; None where the vertical force is <= 0 (no ZMP exists)."""
    fz = force[2]
    if not fz > 0.0:
        return None
    return np.array([-moment[1] / fz, moment[0] / fz])


def _ground_point(force: np.ndarray, moment: np.ndarray) -> np.ndarray:
    point = ground_point(force, moment)
    if point is None:
        raise ValueError(f"vertical ground reaction is {force[2]:.6g} N <= 0: the robot is not "
                         "pressing on the ground and the ZMP is undefined")
    return point


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors: the same products and differences as np.cross,
    without its axis handling (22 us a call, 15% of a closed-loop run)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _static_bodies(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """Ground force and moment about O needed to hold the universe-welded bodies."""
    fixed = model.inertias[0]
    weight = -fixed.mass * model.gravity.linear
    return weight, _cross(fixed.lever, weight)


def ground_wrench(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                  a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Force (N) and moment about the world origin (N m) the ground must supply,
    from the centroidal momentum rate (all bodies, welded ones included)."""
    q, v, a = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v"), as_vector(a, model.nv, "a")
    dhg = call_checked(pin.computeCentroidalMomentumTimeVariation, model, data, q, v, a)
    return _wrench_from(model, data, dhg, model.gravity.linear, _static_bodies(model))


def _wrench_constants(model: pin.Model) -> tuple[float, ...]:
    """``model.gravity.linear`` and :func:`_static_bodies` of the model as nine Python floats,
    for :func:`_ground_wrench_unchecked` (computed once by its caller)."""
    f0, m0 = _static_bodies(model)
    return (*np.asarray(model.gravity.linear, dtype=float).tolist(), *f0.tolist(), *m0.tolist())


def _ground_wrench_unchecked(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                             constants: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ground_wrench` without the input checks, for the loop's hot path: q, v, a finite
    float arrays, ``data`` the model's own, ``constants`` = :func:`_wrench_constants` of the model.

    The operations of :func:`_wrench_from`, one component at a time on Python floats (IEEE
    doubles, as NumPy's): the same numbers, without a dozen small-array calls.
    """
    dhg = pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    mass = data.mass[0]
    c0, c1, c2 = data.com[0].tolist()
    l0, l1, l2 = dhg.linear.tolist()
    a0, a1, a2 = dhg.angular.tolist()
    g0, g1, g2, f0, f1, f2, m0, m1, m2 = constants
    x, y, z = l0 - mass * g0, l1 - mass * g1, l2 - mass * g2
    n0, n1, n2 = (c1 * z - c2 * y) + a0, (c2 * x - c0 * z) + a1, (c0 * y - c1 * x) + a2
    return np.array([x + f0, y + f1, z + f2]), np.array([n0 + m0, n1 + m1, n2 + m2])


def _wrench_from(model: pin.Model, data: pin.Data, dhg, gravity: np.ndarray,
                 static: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    mass = data.mass[0]
    com = data.com[0]
    dP = dhg.linear
    force = dP - mass * gravity
    moment = _cross(com, force) + dhg.angular
    f0, m0 = static
    return force + f0, moment + m0


def zmp(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """ZMP (x, y) in metres on the ground z = 0 from the centroidal momentum rate."""
    return _ground_point(*ground_wrench(model, data, q, v, a))


def zmp_link_sum(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                 a: np.ndarray) -> np.ndarray:
    """ZMP (x, y) in metres by the paper's eq. (1)-(2), summed link by link.

    For each body j with mass m_j, CoM c_j, classical CoM acceleration
    cdd_j and world-frame rotational inertia I_j:
    F = sum m_j (cdd_j - g), M_O = sum [c_j x m_j (cdd_j - g) + I_j w'_j + w_j x I_j w_j],
    which for plane motion is x_zmp = [sum m_j (zdd_j + g) x_j
    - sum m_j xdd_j z_j - sum I_jy Omega''_jy] / sum m_j (zdd_j + g).
    """
    q, v, a = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v"), as_vector(a, model.nv, "a")
    call_checked(pin.forwardKinematics, model, data, q, v, a)
    g = model.gravity.linear
    force, moment = _static_bodies(model)
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        if inertia.mass == 0.0:
            continue
        placement = data.oMi[j]
        rotation = placement.rotation
        r = inertia.lever
        # Local spatial velocity/acceleration of the joint frame -> classical
        # quantities at the body CoM, then to world axes.
        omega, lin = data.v[j].angular, data.v[j].linear
        omega_dot, lin_dot = data.a[j].angular, data.a[j].linear
        v_com = lin + np.cross(omega, r)
        acc_com = rotation @ (lin_dot + np.cross(omega_dot, r) + np.cross(omega, v_com))
        com = placement.act(r)
        inertia_world = rotation @ inertia.inertia @ rotation.T
        w, w_dot = rotation @ omega, rotation @ omega_dot
        f_j = inertia.mass * (acc_com - g)
        force = force + f_j
        moment = moment + np.cross(com, f_j) + inertia_world @ w_dot + np.cross(w, inertia_world @ w)
    return _ground_point(force, moment)


def zmp_from_rnea(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                  a: np.ndarray) -> np.ndarray:
    """ZMP (x, y) from the wrench RNEA sends through the root joint.

    For a floating-base model (joint 1 carries the whole robot) this is the
    ground reaction; bodies welded to the universe are added as static.
    """
    q, v, a = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v"), as_vector(a, model.nv, "a")
    call_checked(pin.rnea, model, data, q, v, a)
    pin.forwardKinematics(model, data, q, v, a)  # rnea leaves oMi stale
    wrench = data.oMi[1].act(data.f[1])
    f0, m0 = _static_bodies(model)
    return _ground_point(wrench.linear + f0, wrench.angular + m0)


def margin(x_zmp: np.ndarray | float, heel: np.ndarray | float, toe: np.ndarray | float) -> np.ndarray:
    """ZMP stability margin, eq. (3): d = min(x_toe - x_zmp, x_zmp - x_heel) (m).

    Positive inside the sole [heel, toe], negative outside. Broadcasts.
    """
    x, h, t = (np.asarray(z, dtype=float) for z in (x_zmp, heel, toe))
    if np.any(h > t):
        raise ValueError("heel must not lie ahead of toe (heel <= toe along x)")
    for name, z in (("x_zmp", x), ("heel", h), ("toe", t)):
        if not np.all(np.isfinite(z)):
            raise ValueError(f"{name} contains NaN or inf")
    return np.minimum(t - x, x - h)


def mzsm(x_zmp_series: np.ndarray, heel: np.ndarray | float, toe: np.ndarray | float) -> np.ndarray:
    """Mean ZMP stability margin, eq. (34): (1/N) sum_k margin(x_zmp(k)) (m).

    The last axis of ``x_zmp_series`` is time; leading axes (runs) are kept.
    """
    series = np.asarray(x_zmp_series, dtype=float)
    if series.ndim == 0 or series.shape[-1] == 0:
        raise ShapeError("x_zmp_series needs at least one sample on its last axis")
    return margin(series, heel, toe).mean(axis=-1)
