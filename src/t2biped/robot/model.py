"""Pinocchio models of the biped and the few dynamics helpers built on them.

Two models of one robot (see :mod:`t2biped.robot.urdf`):

* :func:`stance_model` -- single support, stance (left) foot welded to the
  world, 6 DoF, q = [stance ankle, knee, hip, swing hip, knee, ankle] as in
  the paper's Figure 3, q = 0 standing straight. State x = [q, qd] (12):
  the paper writes R^14, but with the stance foot flat its 7th angle (the
  foot's pitch) is fixed, not a coordinate.
* :func:`floating_model` -- trunk-rooted tree on a sagittal floating base,
  a composite joint PX, PZ, RY named ``base``: q = [x, z, pitch, l_hip,
  l_knee, l_ankle, r_hip, r_knee, r_ankle] (9).

The dynamics helpers are free functions over (model, data), like
Pinocchio's own, so they work on any Pinocchio model.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ShapeError, URDFError
from ..records.safe_files import check_input_file
from .params import BipedParams, DEFAULT_PARAMS
from .urdf import generate

#: Joint names of the stance-rooted model, in configuration order.
STANCE_JOINTS = ("stance_ankle", "stance_knee", "stance_hip", "swing_hip", "swing_knee", "swing_ankle")
#: Joint names of the trunk-rooted model's legs, in configuration order.
FLOATING_JOINTS = ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")
#: Link of the stance-rooted model -> same link of the trunk-rooted model
#: (stance = left, swing = right).
STANCE_TO_TRUNK_LINKS = {
    "stance_foot": "l_foot", "stance_shank": "l_shank", "stance_thigh": "l_thigh", "trunk": "trunk",
    "swing_thigh": "r_thigh", "swing_shank": "r_shank", "swing_foot": "r_foot",
    "stance_heel": "l_heel", "stance_toe": "l_toe", "swing_heel": "r_heel", "swing_toe": "r_toe",
}


def load_urdf(source: str | Path, root_joint: pin.JointModel | None = None,
              root_joint_name: str = "root_joint") -> pin.Model:
    """Build a Pinocchio model from a URDF file path or URDF text.

    The XML is parsed and checked with the standard library first, so that
    a malformed file gives a :class:`URDFError` naming the problem rather
    than a crash deep in the C++ parser -- or, worse, a model that loads:
    urdfdom reads ``<mass value="nan"/>``, ``"inf"`` or ``"abc"`` as 0 with
    only a warning, and ABA then returns NaN. Checked (see
    :func:`check_urdf`): every ``<inertial>`` has a finite mass > 0 and a
    finite, symmetric positive semi-definite inertia; every ``origin`` and
    ``axis`` is finite; joint limits are finite. A path must be a regular
    file (a FIFO would block) of UTF-8 text.
    """
    text: str
    if isinstance(source, os.PathLike) or (isinstance(source, str) and not source.lstrip().startswith("<")):
        if not os.path.exists(source):
            raise URDFError(f"URDF file not found: {Path(source)}")
        path = check_input_file(source, "URDF file", URDFError)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise URDFError(f"cannot read URDF file {path}: {exc.strerror or exc}") from exc
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise URDFError(f"{path} is not a URDF: not UTF-8 text ({exc.reason} at byte "
                            f"{exc.start}; a binary file?)") from exc
        where = str(path)
    elif isinstance(source, str):
        text, where = source, "URDF text"
    else:
        raise URDFError(f"URDF source must be a path or URDF text, got {type(source).__name__}")
    try:
        robot = ET.fromstring(text)
    except (ET.ParseError, ValueError) as exc:
        raise URDFError(f"{where} is not well-formed XML: {exc}") from exc
    if robot.tag != "robot":
        raise URDFError(f"{where}: root element is <{robot.tag}>, expected <robot>")
    if robot.find("link") is None:
        raise URDFError(f"{where}: a URDF needs at least one <link>")
    check_urdf(robot, where)
    try:
        if root_joint is None:
            return pin.buildModelFromXML(text)
        return pin.buildModelFromXML(text, root_joint, root_joint_name)
    except (RuntimeError, ValueError) as exc:
        raise URDFError(f"{where}: Pinocchio cannot build a model: {exc}") from exc


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _numbers(element: ET.Element, attribute: str, count: int, what: str, where: str,
             default: str | None = None, finite: bool = True) -> list[float]:
    """``count`` floats from a whitespace-separated attribute, or URDFError."""
    text = element.get(attribute, default)
    if text is None:
        raise URDFError(f"{where}: {what} has no '{attribute}' attribute")
    parts = text.split()
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(values) != count or len(parts) != count:
        raise URDFError(f"{where}: {what} {attribute}={text!r} is not {count} number(s)")
    bad = [v for v in values if (not math.isfinite(v) if finite else math.isnan(v))]
    if bad:
        raise URDFError(f"{where}: {what} {attribute}={text!r} is not finite")
    return values


def _check_origins(parent: ET.Element, what: str, where: str) -> None:
    for origin in parent.findall("origin"):
        for attribute in ("xyz", "rpy"):
            _numbers(origin, attribute, 3, f"{what} <origin>", where, default="0 0 0")


def check_urdf(robot: ET.Element, where: str = "URDF") -> None:
    """Refuse physically meaningless values in a parsed ``<robot>``, naming
    the link or joint (raises :class:`URDFError`).

    Each link's ``<inertial>`` must hold ``<mass value>`` finite and > 0 and
    ``<inertia>`` with six finite entries forming a positive semi-definite
    tensor; every ``<origin>`` (inertial, visual, collision, joint) has
    finite ``xyz`` and ``rpy``; a joint's ``<axis xyz>`` is finite and not
    zero; ``<limit>`` attributes are finite numbers (urdfdom refuses inf
    there too, with a less helpful message).
    """
    for link in robot.findall("link"):
        name = link.get("name", "?")
        what = f"link {name!r}"
        inertial = link.find("inertial")
        if inertial is not None:
            _check_origins(inertial, f"{what} <inertial>", where)
            mass_el = inertial.find("mass")
            if mass_el is None:
                raise URDFError(f"{where}: {what} has <inertial> without <mass>")
            (mass,) = _numbers(mass_el, "value", 1, f"{what} <mass>", where)
            if not mass > 0.0:
                raise URDFError(f"{where}: {what} <mass value> is {mass!r}; a link with "
                                "<inertial> needs a mass > 0 kg")
            inertia_el = inertial.find("inertia")
            if inertia_el is None:
                raise URDFError(f"{where}: {what} has <inertial> without <inertia>")
            i = {k: _numbers(inertia_el, k, 1, f"{what} <inertia>", where)[0] for k in _INERTIA_KEYS}
            tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]],
                               [i["ixy"], i["iyy"], i["iyz"]],
                               [i["ixz"], i["iyz"], i["izz"]]])
            eig = np.linalg.eigvalsh(tensor)
            if eig[0] < -1e-12 * max(1.0, float(np.abs(eig).max())):
                raise URDFError(f"{where}: {what} <inertia> is not positive semi-definite "
                                f"(eigenvalues {', '.join(f'{e:.6g}' for e in eig)})")
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                _check_origins(element, f"{what} <{kind}>", where)
    for joint in robot.findall("joint"):
        what = f"joint {joint.get('name', '?')!r}"
        _check_origins(joint, what, where)
        axis = joint.find("axis")
        if axis is not None:
            xyz = _numbers(axis, "xyz", 3, f"{what} <axis>", where, default="1 0 0")
            if not any(xyz):
                raise URDFError(f"{where}: {what} <axis xyz> is zero")
        limit = joint.find("limit")
        if limit is not None:
            for attribute in ("lower", "upper", "effort", "velocity"):
                if limit.get(attribute) is not None:
                    _numbers(limit, attribute, 1, f"{what} <limit>", where)


def check_data(model: pin.Model, data: pin.Data) -> None:
    """Raise :class:`ShapeError` naming ``data`` unless it was made by
    ``model.createData()`` for a model of the same structure (joints, nv,
    frames). Pinocchio itself answers ``boost::bad_get`` or crashes."""
    if not isinstance(model, pin.Model):
        raise ShapeError(f"model must be a pinocchio.Model, got {type(model).__name__}")
    if not isinstance(data, pin.Data):
        raise ShapeError(f"data must be a pinocchio.Data (model.createData()), got {type(data).__name__}")
    if (len(data.joints) != model.njoints or len(data.oMi) != model.njoints
            or data.tau.shape[0] != model.nv or len(data.oMf) != model.nframes):
        raise ShapeError(
            f"data does not belong to model {model.name!r}: data has {len(data.joints)} joints, "
            f"nv = {data.tau.shape[0]}, {len(data.oMf)} frames; the model has {model.njoints} joints, "
            f"nv = {model.nv}, {model.nframes} frames (use model.createData())")


def call_checked(fn, model: pin.Model, data: pin.Data, *args):
    """``fn(model, data, *args)`` after :func:`check_data`; a joint-type
    mismatch that passes the cheap check (Pinocchio's ``boost::bad_get``)
    becomes a :class:`ShapeError` naming ``data`` too."""
    check_data(model, data)
    try:
        return fn(model, data, *args)
    except RuntimeError as exc:
        if "bad_get" in str(exc):
            raise ShapeError(f"data does not belong to model {model.name!r}: its joint types "
                             "differ (use model.createData())") from exc
        raise


def sagittal_base() -> pin.JointModel:
    """The planar floating base in the x-z plane: PX, then PZ, then RY.

    ``pin.JointModelPlanar`` moves in x-y about z, hence the composite.
    """
    joint = pin.JointModelComposite()
    joint.addJoint(pin.JointModelPX())
    joint.addJoint(pin.JointModelPZ())
    joint.addJoint(pin.JointModelRY())
    return joint


def _gravity(model: pin.Model, params: BipedParams) -> pin.Model:
    model.gravity = pin.Motion(np.array([0.0, 0.0, -params.gravity]), np.zeros(3))
    return model


def stance_model(params: BipedParams | None = None) -> pin.Model:
    """Single-support model rooted at the stance foot (6 DoF, see module doc)."""
    p = DEFAULT_PARAMS if params is None else params
    return _gravity(load_urdf(generate(p, root="stance")), p)


def floating_model(params: BipedParams | None = None) -> pin.Model:
    """Trunk-rooted model on the sagittal floating base ``base`` (9 DoF)."""
    p = DEFAULT_PARAMS if params is None else params
    return _gravity(load_urdf(generate(p, root="trunk"), sagittal_base(), "base"), p)


@lru_cache(maxsize=8)
def _cached_stance(params: BipedParams) -> tuple[pin.Model, pin.Data]:
    model = stance_model(params)
    return model, model.createData()


def as_vector(x: np.ndarray | list[float], size: int, name: str) -> np.ndarray:
    """``x`` as a finite float vector of length ``size``, or a ShapeError/ValueError."""
    arr = np.asarray(x, dtype=float)
    if arr.shape != (size,):
        raise ShapeError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf: {arr}")
    return arr


# --- dynamics --------------------------------------------------------------

def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Joint-space inertia M(q) from CRBA, symmetrized (C++ fills the upper triangle)."""
    q = as_vector(q, model.nq, "q")
    M = call_checked(pin.crba, model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def nonlinear_effects(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h(q, qd) = C(q, qd) qd + G(q), from RNEA with zero acceleration."""
    q, v = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v")
    return call_checked(pin.rnea, model, data, q, v, np.zeros(model.nv))


def inverse_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray) -> np.ndarray:
    """tau = M(q) a + h(q, qd) by RNEA."""
    q, v, a = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v"), as_vector(a, model.nv, "a")
    return call_checked(pin.rnea, model, data, q, v, a)


def forward_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                     tau: np.ndarray) -> np.ndarray:
    """qdd = M(q)^-1 (tau - h(q, qd)) by ABA."""
    q, v, tau = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v"), as_vector(tau, model.nv, "tau")
    return call_checked(pin.aba, model, data, q, v, tau)


def mechanical_energy(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> float:
    """Kinetic plus potential energy (J); bodies welded to the world add a constant."""
    q, v = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v")
    check_data(model, data)
    return float(pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q))


# --- kinematics ------------------------------------------------------------

def total_com(model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[float, np.ndarray]:
    """(mass, CoM) of the whole robot, including bodies welded to the world.

    ``pin.centerOfMass`` leaves out ``model.inertias[0]`` (what the URDF
    welds to the universe: the stance foot, or a fixed root link).
    """
    q = as_vector(q, model.nq, "q")
    com = call_checked(pin.centerOfMass, model, data, q)
    return _com_with_fixed(model, data, com)


def _total_com_unchecked(model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[float, np.ndarray]:
    """:func:`total_com` without the input checks (the loop's hot path)."""
    return _com_with_fixed(model, data, pin.centerOfMass(model, data, q))


def _com_with_fixed(model: pin.Model, data: pin.Data, com: np.ndarray) -> tuple[float, np.ndarray]:
    m_moving = data.mass[0]
    fixed = model.inertias[0]
    mass = m_moving + fixed.mass
    return float(mass), (m_moving * com + fixed.mass * fixed.lever) / mass


def frame_position(model: pin.Model, data: pin.Data, q: np.ndarray, frame: str) -> np.ndarray:
    """World position (m) of a named frame (link, joint or marker)."""
    q = as_vector(q, model.nq, "q")
    if not model.existFrame(frame):
        raise ValueError(f"model {model.name!r} has no frame {frame!r}")
    call_checked(pin.framesForwardKinematics, model, data, q)
    return data.oMf[model.getFrameId(frame)].translation.copy()


def landmarks(model: pin.Model, data: pin.Data, q: np.ndarray) -> dict[str, np.ndarray]:
    """World positions (m) the controllers use, for the stance-rooted model.

    Keys: ``hip`` (the stance hip axis, which in the sagittal plane is also
    the swing hip), ``swing_ankle``, ``trunk_com``, ``heel`` and ``toe`` (of
    the stance sole), ``swing_heel``, ``swing_toe``.
    """
    q = as_vector(q, model.nq, "q")
    call_checked(pin.framesForwardKinematics, model, data, q)
    return _read_landmarks(model, data, _landmark_ids(model))


#: Frame names of :func:`landmarks` (key -> frame), after ``hip`` and ``trunk_com`` (joint placements).
_LANDMARK_FRAMES = (("swing_ankle", "swing_ankle"), ("heel", "stance_heel"), ("toe", "stance_toe"),
                    ("swing_heel", "swing_heel"), ("swing_toe", "swing_toe"))
#: id(model) -> (model, (trunk joint id, trunk CoM lever, frame ids)); the model is held so the id stays its own.
_LANDMARK_IDS: dict[int, tuple] = {}


def _landmark_ids(model: pin.Model) -> tuple:
    entry = _LANDMARK_IDS.get(id(model))
    if entry is None or entry[0] is not model:
        trunk = model.getJointId("stance_hip")
        ids = (trunk, tuple(model.getFrameId(frame) for _, frame in _LANDMARK_FRAMES))
        entry = _LANDMARK_IDS[id(model)] = (model, ids)
    return entry[1]


def _read_landmarks(model: pin.Model, data: pin.Data, ids: tuple) -> dict[str, np.ndarray]:
    trunk, frames = ids
    oMf, placement = data.oMf, data.oMi[trunk]
    marks = {"hip": placement.translation.copy()}
    marks["swing_ankle"] = oMf[frames[0]].translation.copy()
    marks["trunk_com"] = placement.act(model.inertias[trunk].lever)
    for (key, _), fid in zip(_LANDMARK_FRAMES[1:], frames[1:]):
        marks[key] = oMf[fid].translation.copy()
    return marks


def stance_to_floating(q: np.ndarray, v: np.ndarray | None = None,
                       params: BipedParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Map a stance-rooted (q, qd) to the floating model's (q, qd).

    The base pose is the trunk's placement found by forward kinematics up
    the stance leg; the stance (left) leg's angles change sign (reversed
    chain), the swing (right) leg's do not. Both models share one world
    frame, so every link lands at the same place.
    """
    p = DEFAULT_PARAMS if params is None else params
    model, data = _cached_stance(p)
    q = as_vector(q, 6, "q")
    v = np.zeros(6) if v is None else as_vector(v, 6, "v")
    pin.forwardKinematics(model, data, q, v)
    trunk = model.getJointId("stance_hip")
    placement = data.oMi[trunk]
    rotation = placement.rotation
    pitch = np.arctan2(rotation[0, 2], rotation[0, 0])
    twist = pin.getVelocity(model, data, trunk, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    legs_q = np.array([-q[2], -q[1], -q[0], q[3], q[4], q[5]])
    legs_v = np.array([-v[2], -v[1], -v[0], v[3], v[4], v[5]])
    q_float = np.concatenate([[placement.translation[0], placement.translation[2], pitch], legs_q])
    v_float = np.concatenate([[twist.linear[0], twist.linear[2], twist.angular[1]], legs_v])
    return q_float, v_float


def summary(model: pin.Model) -> str:
    """One line per joint: name, limits; plus the total mass."""
    data = model.createData()
    mass, _ = total_com(model, data, pin.neutral(model))
    lines = [f"model {model.name}: nq={model.nq} nv={model.nv} mass={mass:.4f} kg"]
    for j in range(1, model.njoints):
        i = model.idx_qs[j]
        nq = model.nqs[j]
        lo = model.lowerPositionLimit[i:i + nq]
        hi = model.upperPositionLimit[i:i + nq]
        lines.append(f"  joint {j} {model.names[j]:<13} q[{i}:{i + nq}] limits "
                     + ", ".join(f"[{a:+.2f}, {b:+.2f}]" for a, b in zip(lo, hi)))
    return "\n".join(lines)
