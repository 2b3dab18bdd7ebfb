"""URDF generator for the 7-link biped.

Two descriptions of the same robot come from one :class:`BipedParams`:

``root="trunk"``
    ``biped7.urdf``: the usual tree rooted at the trunk (frame on the hip
    axis), legs ``l_`` (y = +hip_half_width) and ``r_`` (y = -hip_half_width),
    six revolute pitch joints hip, knee, ankle per leg. This is what other
    tools (yourdfpy, Meshcat, a floating base in Pinocchio) expect.
``root="stance"``
    ``biped7_stance.urdf``: single support with the left foot flat on the
    ground. The root link ``ground`` is the world (its origin on the ground
    under the stance ankle, y = 0 on the trunk's mid-plane), the stance foot
    is welded to it and the chain runs up the stance leg, through the trunk,
    down the swing leg. Joint order (the paper's Figure 3): stance ankle,
    knee, hip, swing hip, knee, ankle. A reversed joint measures the
    negative of its trunk-rooted angle: q_stance_ankle = -q_l_ankle, etc.

Each foot carries ``*_heel`` and ``*_toe`` frames on the sole (massless
links on fixed joints). Inertia tensors are diagonal with
ixx = iyy = izz = the Table 1 pitch inertia: only iyy enters the sagittal
dynamics, and equal moments make a valid (triangle-inequality) 3-D tensor.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from ..errors import ParameterError
from ..records.safe_files import check_output_dir, commit, discard, stage
from ._xml import _COLORS, _num, _vec
from .mjcf import MJCF_FILE, generate_mjcf
from .params import BipedParams, DEFAULT_PARAMS

Root = Literal["trunk", "stance"]

#: File names written by :func:`write_all`.
URDF_FILES: dict[str, str] = {"trunk": "biped7.urdf", "stance": "biped7_stance.urdf"}

def _inertial(mass: float, com: tuple[float, float, float], inertia: float) -> str:
    i = _num(inertia)
    return (f'    <inertial>\n      <origin xyz="{_vec(*com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_num(mass)}"/>\n'
            f'      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>\n'
            f'    </inertial>\n')


def _box(size: tuple[float, float, float], center: tuple[float, float, float], material: str) -> str:
    geometry = f'<geometry><box size="{_vec(*size)}"/></geometry>'
    origin = f'<origin xyz="{_vec(*center)}" rpy="0 0 0"/>'
    return (f'    <visual>\n      {origin}\n      {geometry}\n      <material name="{material}"/>\n    </visual>\n'
            f'    <collision>\n      {origin}\n      {geometry}\n    </collision>\n')


def _link(name: str, body: str = "") -> str:
    return f'  <link name="{name}">\n{body}  </link>\n' if body else f'  <link name="{name}"/>\n'


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple[float, float, float],
           limits: tuple[float, float] | None = None, p: BipedParams | None = None) -> str:
    body = (f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{_vec(*xyz)}" rpy="0 0 0"/>\n')
    if kind == "revolute":
        assert limits is not None and p is not None
        body += ('    <axis xyz="0 1 0"/>\n'
                 f'    <limit lower="{_num(limits[0])}" upper="{_num(limits[1])}" '
                 f'effort="{_num(p.joint_effort_limit)}" velocity="{_num(p.joint_velocity_limit)}"/>\n')
    return f'  <joint name="{name}" type="{kind}">\n{body}  </joint>\n'


class _Parts:
    """Inertial and visual blocks of each link, in frames on a joint axis.

    ``up`` selects the frame convention of the leg links: False for the
    trunk-rooted chain (frame at the proximal joint, link hangs along -z),
    True for the reversed stance leg (frame at the distal joint, link rises
    along +z).
    """

    def __init__(self, p: BipedParams):
        self.p = p

    def trunk(self) -> str:
        p = self.p
        zc = p.trunk_com_fraction * p.trunk_length
        return (_inertial(p.trunk_mass, (0, 0, zc), p.trunk_inertia)
                + _box((p.trunk_depth, p.trunk_width, p.trunk_length), (0, 0, p.trunk_length / 2), "trunk"))

    def segment(self, length: float, mass: float, inertia: float, com_fraction: float,
                material: str, up: bool) -> str:
        p = self.p
        # com_fraction is measured from the proximal (upper) joint downwards.
        zc = (1.0 - com_fraction) * length if up else -com_fraction * length
        zbox = length / 2 if up else -length / 2
        return (_inertial(mass, (0, 0, zc), inertia)
                + _box((p.leg_depth, p.leg_width, length), (0, 0, zbox), material))

    def foot(self, material: str) -> str:
        p = self.p
        return (_inertial(p.foot_mass, (p.foot_com_x, 0, -p.ankle_height / 2), p.foot_inertia)
                + _box((p.sole_length, p.foot_width, p.ankle_height),
                       ((p.toe_length - p.heel_length) / 2, 0, -p.ankle_height / 2), material))

    def sole_frames(self, foot: str, prefix: str) -> str:
        p = self.p
        return (_link(f"{prefix}_heel") + _joint(f"{prefix}_heel_fixed", "fixed", foot, f"{prefix}_heel",
                                                  (-p.heel_length, 0, -p.ankle_height))
                + _link(f"{prefix}_toe") + _joint(f"{prefix}_toe_fixed", "fixed", foot, f"{prefix}_toe",
                                                   (p.toe_length, 0, -p.ankle_height)))


def _hanging_leg(parts: _Parts, prefix: str, parent: str, hip_y: float, material: str,
                 hip: str, knee: str, ankle: str, thigh: str, shank: str, foot: str) -> str:
    """A leg hanging from the trunk, in the trunk-rooted joint convention."""
    p = parts.p
    return (_link(thigh, parts.segment(p.thigh_length, p.thigh_mass, p.thigh_inertia,
                                       p.thigh_com_fraction, material, up=False))
            + _joint(hip, "revolute", parent, thigh, (0, hip_y, 0), p.hip_limits, p)
            + _link(shank, parts.segment(p.shank_length, p.shank_mass, p.shank_inertia,
                                         p.shank_com_fraction, material, up=False))
            + _joint(knee, "revolute", thigh, shank, (0, 0, -p.thigh_length), p.knee_limits, p)
            + _link(foot, parts.foot(material))
            + _joint(ankle, "revolute", shank, foot, (0, 0, -p.shank_length), p.ankle_limits, p)
            + parts.sole_frames(foot, prefix))


def _materials() -> str:
    return "".join(f'  <material name="{name}"><color rgba="{_vec(*rgba)}"/></material>\n'
                   for name, rgba in _COLORS.items())


def _flip(limits: tuple[float, float]) -> tuple[float, float]:
    return (-limits[1], -limits[0])


def generate(params: BipedParams | None = None, root: Root = "trunk") -> str:
    """URDF text of the biped.

    Parameters
    ----------
    params:
        Geometry and inertia; :data:`DEFAULT_PARAMS` (Table 1) when None.
    root:
        ``"trunk"`` for the trunk-rooted tree, ``"stance"`` for the
        stance-foot-rooted single-support chain (see the module docstring).
    """
    p = DEFAULT_PARAMS if params is None else params
    if not isinstance(p, BipedParams):
        raise ParameterError(f"params must be a BipedParams, got {type(p).__name__}")
    parts = _Parts(p)
    w = p.hip_half_width
    if root == "trunk":
        body = (_link("trunk", parts.trunk())
                + _hanging_leg(parts, "l", "trunk", +w, "left", "l_hip", "l_knee", "l_ankle",
                               "l_thigh", "l_shank", "l_foot")
                + _hanging_leg(parts, "r", "trunk", -w, "right", "r_hip", "r_knee", "r_ankle",
                               "r_thigh", "r_shank", "r_foot"))
        name = "biped7"
    elif root == "stance":
        # The stance leg's link frames sit on their distal joint axis (ankle
        # for the shank, knee for the thigh) so each reversed joint rotates
        # its child about the child's own frame origin.
        body = (_link("ground")
                + _link("stance_foot", parts.foot("left"))
                + _joint("stance_sole_fixed", "fixed", "ground", "stance_foot", (0, w, p.ankle_height))
                + parts.sole_frames("stance_foot", "stance")
                + _link("stance_shank", parts.segment(p.shank_length, p.shank_mass, p.shank_inertia,
                                                      p.shank_com_fraction, "left", up=True))
                + _joint("stance_ankle", "revolute", "stance_foot", "stance_shank", (0, 0, 0),
                         _flip(p.ankle_limits), p)
                + _link("stance_thigh", parts.segment(p.thigh_length, p.thigh_mass, p.thigh_inertia,
                                                      p.thigh_com_fraction, "left", up=True))
                + _joint("stance_knee", "revolute", "stance_shank", "stance_thigh", (0, 0, p.shank_length),
                         _flip(p.knee_limits), p)
                + _link("trunk", parts.trunk())
                # The hip axis is along y, so moving the joint frame by -w in
                # y keeps the axis and puts the trunk frame on its mid-plane.
                + _joint("stance_hip", "revolute", "stance_thigh", "trunk", (0, -w, p.thigh_length),
                         _flip(p.hip_limits), p)
                + _hanging_leg(parts, "swing", "trunk", -w, "right", "swing_hip", "swing_knee",
                               "swing_ankle", "swing_thigh", "swing_shank", "swing_foot"))
        name = "biped7_stance"
    else:
        raise ParameterError(f"root must be 'trunk' or 'stance', got {root!r}")
    return (f'<?xml version="1.0"?>\n<!-- Generated by t2biped.robot.urdf.generate(root="{root}"); '
            f'do not edit: run `t2biped urdf` -->\n<robot name="{name}">\n{_materials()}{body}</robot>\n')


def write_all(out_dir: str | Path, params: BipedParams | None = None) -> list[Path]:
    """Write both URDFs and the MJCF (:mod:`t2biped.robot.mjcf`, default contact
    preset) into ``out_dir`` (created) as a unit; return their paths.

    Every file is written to a temporary file first and renamed only when
    all are complete (:mod:`t2biped.records.safe_files`): a failed write (a full disk)
    changes none, leaves no temporary file, and its ``OSError`` names the
    file that failed. A target that is a directory or not a regular file
    (a FIFO, ``/dev/null``) is refused with a :class:`~t2biped.errors.PathError`.
    """
    out = check_output_dir(out_dir, "URDF folder")
    texts = {out / filename: generate(params, root=root)  # type: ignore[arg-type]
             for root, filename in URDF_FILES.items()}
    texts[out / MJCF_FILE] = generate_mjcf(params)
    out.mkdir(parents=True, exist_ok=True)
    staged = []
    try:
        for path, text in texts.items():
            staged.append(stage(path, text, what="URDF file" if path.suffix == ".urdf" else "MJCF file"))
    except BaseException:
        discard(staged)
        raise
    return commit(staged)
