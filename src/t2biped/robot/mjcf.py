r"""MJCF (MuJoCo) description of the 7-link biped, generated from :class:`BipedParams`.

The same robot as :mod:`t2biped.robot.urdf` (same masses, inertias, CoM
positions, link lengths and link frames as the stance-rooted URDF), but
with the **stance foot as the floating root** so the foot can rock, slide
and lift off a ground plane:

* world: a ground plane z = 0 and the body ``stance_foot``, its frame on
  the stance ankle axis (y = +hip_half_width), joined to the world by a
  planar base ``base_x`` (slide x), ``base_z`` (slide z), ``base_pitch``
  (hinge y through the sole point under the ankle), in that order. With
  ``qpos[0:3] = (x, z, pitch)`` the sole point under the ankle sits at
  world (x, hip_half_width, z) and the foot is pitched by ``pitch``
  (positive turns +z toward +x: the toe goes down, the heel up).
* then the six revolute joints of :func:`t2biped.robot.model.stance_model` with
  the same names, order, axes (+y) and signs: ``stance_ankle``,
  ``stance_knee``, ``stance_hip``, ``swing_hip``, ``swing_knee``,
  ``swing_ankle``. Hence ``qpos[3:9]``, ``qvel[3:9]`` are the stance
  model's (q, qd), and with the base at zero every body frame is where
  Pinocchio puts the link frame of the same name.
* both feet carry a collision box of the sole (heel_length behind to
  toe_length ahead of the ankle, ankle_height tall, foot_width wide), the
  only geoms that collide, and only with the ground (contype 2 /
  conaffinity 1 on the feet, 1 / 1 on the ground: foot-ground pairs pass
  the bit test, foot-foot pairs do not). The other links' boxes are
  visual only (contype = conaffinity = 0).
* no joint limits, no joint damping or armature, motors of gear 1 with an
  unlimited control range on the six joints (ctrl = joint torque, N m).

Inertias are diagonal with ixx = iyy = izz = the Table 1 pitch inertia,
as in the URDF. Contact parameters come from :class:`ContactParams`.
``fixed_base=True`` drops the three base joints: the stance foot is then
welded to the world exactly as in the stance model (a check of the
dynamics against :func:`pinocchio.aba`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ParameterError
from .params import BipedParams, DEFAULT_PARAMS
from ._xml import _COLORS, _num, _vec

__all__ = ["ContactParams", "DEFAULT_CONTACT", "MJCF_FILE", "BASE_JOINTS", "generate_mjcf"]

#: File name written next to the URDFs by :func:`t2biped.robot.urdf.write_all`.
MJCF_FILE = "biped7_mujoco.xml"
#: The planar base joints of the stance foot, in qpos order.
BASE_JOINTS = ("base_x", "base_z", "base_pitch")

_CONES = ("pyramidal", "elliptic")
_INTEGRATORS = ("Euler", "implicitfast", "RK4")


@dataclass(frozen=True)
class ContactParams:
    r"""MuJoCo substep and the foot-ground contact model (SI units).

    The defaults keep the 60 g foot from sinking or flipping (MuJoCo's own
    defaults let it): a substep of 0.5 ms or less, a contact time constant
    of twice the substep with damping ratio 1 (critically damped, as stiff
    as MuJoCo allows: ``solref`` below :math:`2\,\Delta t` is unstable and
    MuJoCo would silently clamp it) and a hard impedance ``solimp``.
    """

    timestep: float = 0.0005
    r"""Substep :math:`\Delta t` (s); must divide the sample time T a whole
    number of times (:meth:`substeps`)."""
    time_constant: float | None = None
    r"""``solref[0]``, the contact's time constant (s); None means
    :math:`2\,\Delta t`. Must be :math:`\ge 2\,\Delta t`."""
    damping_ratio: float = 1.0
    """``solref[1]``, the contact's damping ratio (1: critically damped); > 0."""
    solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    """(d0, d_width, width): impedance from d0 at zero penetration to
    d_width at ``width`` metres of penetration; 0 < d0 <= d_width < 1, width > 0."""
    friction: float = 1.0
    """Sliding friction coefficient of the foot-ground contact; > 0."""
    cone: str = "pyramidal"
    """Friction cone: "pyramidal" or "elliptic"."""
    integrator: str = "Euler"
    """MuJoCo integrator: "Euler" (semi-implicit), "implicitfast" or "RK4"."""
    initial_depth: float = 1e-6
    """Depth of the sole below the ground at reset (m). A contact at
    distance exactly 0 gets no force on the first substep, so the foot
    starts 1 um in; >= 0 and below the solimp width."""

    def __post_init__(self) -> None:
        for name in ("timestep", "damping_ratio", "friction", "initial_depth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"ContactParams.{name} must be a finite number, got {value!r}")
        for name in ("timestep", "damping_ratio", "friction"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"ContactParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.time_constant is not None:
            tc = self.time_constant
            if isinstance(tc, bool) or not isinstance(tc, (int, float)) or not math.isfinite(tc):
                raise ParameterError(f"ContactParams.time_constant must be a finite number or None, got {tc!r}")
            if tc < 2.0 * self.timestep * (1.0 - 1e-12):
                raise ParameterError(f"ContactParams.time_constant must be >= 2 timestep "
                                     f"({2.0 * self.timestep:g} s), got {tc!r}")
        try:
            d0, d1, width = (float(v) for v in self.solimp)
        except (TypeError, ValueError):
            raise ParameterError(f"ContactParams.solimp must be three numbers, got {self.solimp!r}") from None
        if not (0.0 < d0 <= d1 < 1.0) or not (math.isfinite(width) and width > 0.0):
            raise ParameterError(f"ContactParams.solimp must satisfy 0 < d0 <= d_width < 1 and width > 0, "
                                 f"got {self.solimp!r}")
        if self.cone not in _CONES:
            raise ParameterError(f"ContactParams.cone must be one of {_CONES}, got {self.cone!r}")
        if self.integrator not in _INTEGRATORS:
            raise ParameterError(f"ContactParams.integrator must be one of {_INTEGRATORS}, "
                                 f"got {self.integrator!r}")
        if not 0.0 <= self.initial_depth < width:
            raise ParameterError(f"ContactParams.initial_depth must lie in [0, solimp width = {width:g}) m, "
                                 f"got {self.initial_depth!r}")

    @property
    def solref(self) -> tuple[float, float]:
        """(time constant [s], damping ratio) as MuJoCo's ``solref``."""
        tc = 2.0 * self.timestep if self.time_constant is None else float(self.time_constant)
        return tc, float(self.damping_ratio)

    def substeps(self, sample_time: float) -> int:
        """Substeps per sample, T / timestep, or ParameterError if it is not a whole number."""
        ratio = float(sample_time) / self.timestep
        n = int(round(ratio))
        if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
            raise ParameterError(f"ContactParams.timestep ({self.timestep:g} s) must divide the sample "
                                 f"time T = {sample_time:g} s a whole number of times (ratio {ratio:.6g})")
        return n


DEFAULT_CONTACT = ContactParams()


def _body_inertial(mass: float, com: tuple[float, float, float], inertia: float) -> str:
    i = _num(inertia)
    return f'<inertial pos="{_vec(*com)}" mass="{_num(mass)}" diaginertia="{i} {i} {i}"/>'


def _box(name: str, size: tuple[float, float, float], center: tuple[float, float, float],
         material: str, collide: bool) -> str:
    half = _vec(*(s / 2 for s in size))
    kind = 'class="sole"' if collide else 'class="visual"'
    return f'<geom name="{name}" {kind} type="box" size="{half}" pos="{_vec(*center)}" material="{material}"/>'


def _hinge(name: str) -> str:
    return f'<joint name="{name}" type="hinge" axis="0 1 0"/>'


def _foot_geoms(p: BipedParams, prefix: str, material: str) -> list[str]:
    """Inertial, sole box and heel/toe/sole sites of a foot (frame on the ankle axis)."""
    h = p.ankle_height
    return [_body_inertial(p.foot_mass, (p.foot_com_x, 0, -h / 2), p.foot_inertia),
            _box(f"{prefix}_sole", (p.sole_length, p.foot_width, h),
                 ((p.toe_length - p.heel_length) / 2, 0, -h / 2), material, collide=True),
            f'<site name="{prefix}_sole_frame" pos="0 0 {_num(-h)}"/>',
            f'<site name="{prefix}_heel" pos="{_vec(-p.heel_length, 0, -h)}"/>',
            f'<site name="{prefix}_toe" pos="{_vec(p.toe_length, 0, -h)}"/>']


def _segment(p: BipedParams, name: str, length: float, mass: float, inertia: float,
             com_fraction: float, material: str, up: bool) -> list[str]:
    # Same convention as urdf._Parts.segment: the reversed stance leg's
    # frames sit on the distal joint and the link rises along +z.
    zc = (1.0 - com_fraction) * length if up else -com_fraction * length
    zbox = length / 2 if up else -length / 2
    return [_body_inertial(mass, (0, 0, zc), inertia),
            _box(f"{name}_box", (p.leg_depth, p.leg_width, length), (0, 0, zbox), material, collide=False)]


def _nest(bodies: list[tuple[str, tuple[float, float, float], list[str]]], depth: int) -> str:
    """Bodies nested one inside the next: (name, pos in parent, lines)."""
    if not bodies:
        return ""
    name, pos, lines = bodies[0]
    pad = "  " * depth
    inner = "".join(f"{pad}  {line}\n" for line in lines)
    return (f'{pad}<body name="{name}" pos="{_vec(*pos)}">\n{inner}'
            f'{_nest(bodies[1:], depth + 1)}{pad}</body>\n')


def generate_mjcf(params: BipedParams | None = None, contact: ContactParams | None = None,
                  fixed_base: bool = False) -> str:
    """MJCF text of the biped on the ground (see the module docstring).

    Parameters
    ----------
    params:
        Geometry and inertia; :data:`DEFAULT_PARAMS` (Table 1) when None.
    contact:
        Substep and contact model; :data:`DEFAULT_CONTACT` when None.
    fixed_base:
        Weld the stance foot to the world (no base joints): the stance
        model's dynamics, for checks.
    """
    p = DEFAULT_PARAMS if params is None else params
    c = DEFAULT_CONTACT if contact is None else contact
    if not isinstance(p, BipedParams):
        raise ParameterError(f"params must be a BipedParams, got {type(p).__name__}")
    if not isinstance(c, ContactParams):
        raise ParameterError(f"contact must be a ContactParams, got {type(c).__name__}")
    w, h = p.hip_half_width, p.ankle_height
    base = [] if fixed_base else [
        '<joint name="base_x" type="slide" axis="1 0 0"/>',
        '<joint name="base_z" type="slide" axis="0 0 1"/>',
        f'<joint name="base_pitch" type="hinge" axis="0 1 0" pos="0 0 {_num(-h)}"/>']
    trunk = [_body_inertial(p.trunk_mass, (0, 0, p.trunk_com_fraction * p.trunk_length), p.trunk_inertia),
             _box("trunk_box", (p.trunk_depth, p.trunk_width, p.trunk_length), (0, 0, p.trunk_length / 2),
                  "trunk", collide=False)]
    stance_leg = [
        ("stance_foot", (0, w, h), base + _foot_geoms(p, "stance", "left")),
        ("stance_shank", (0, 0, 0), [_hinge("stance_ankle")] + _segment(
            p, "stance_shank", p.shank_length, p.shank_mass, p.shank_inertia, p.shank_com_fraction, "left", True)),
        ("stance_thigh", (0, 0, p.shank_length), [_hinge("stance_knee")] + _segment(
            p, "stance_thigh", p.thigh_length, p.thigh_mass, p.thigh_inertia, p.thigh_com_fraction, "left", True)),
        # As in the URDF: the hip frame moves by -w along the (y) axis so the
        # trunk frame lies on the mid-plane.
        ("trunk", (0, -w, p.thigh_length), [_hinge("stance_hip")] + trunk),
        ("swing_thigh", (0, -w, 0), [_hinge("swing_hip")] + _segment(
            p, "swing_thigh", p.thigh_length, p.thigh_mass, p.thigh_inertia, p.thigh_com_fraction, "right", False)),
        ("swing_shank", (0, 0, -p.thigh_length), [_hinge("swing_knee")] + _segment(
            p, "swing_shank", p.shank_length, p.shank_mass, p.shank_inertia, p.shank_com_fraction, "right", False)),
        ("swing_foot", (0, 0, -p.shank_length), [_hinge("swing_ankle")] + _foot_geoms(p, "swing", "right")),
    ]
    tc, dr = c.solref
    d0, d1, width = c.solimp
    contact_attrs = (f'friction="{_num(c.friction)} 0.005 0.0001" solref="{_num(tc)} {_num(dr)}" '
                     f'solimp="{_vec(d0, d1, width)}" condim="3"')
    materials = "".join(f'    <material name="{name}" rgba="{_vec(*rgba)}"/>\n' for name, rgba in _COLORS.items())
    motors = "".join(f'    <motor name="{j}" joint="{j}" gear="1" ctrllimited="false"/>\n'
                     for j in ("stance_ankle", "stance_knee", "stance_hip", "swing_hip", "swing_knee",
                               "swing_ankle"))
    name = "biped7_mujoco_fixed" if fixed_base else "biped7_mujoco"
    return (f'<?xml version="1.0"?>\n<!-- Generated by t2biped.robot.mjcf.generate_mjcf(); '
            f'do not edit: run `t2biped urdf` -->\n<mujoco model="{name}">\n'
            f'  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>\n'
            f'  <option timestep="{_num(c.timestep)}" gravity="0 0 {_num(-p.gravity)}" '
            f'integrator="{c.integrator}" cone="{c.cone}"/>\n'
            f'  <default>\n'
            f'    <joint limited="false" damping="0" armature="0" frictionloss="0"/>\n'
            f'    <default class="visual"><geom contype="0" conaffinity="0" group="1"/></default>\n'
            f'    <default class="sole"><geom contype="2" conaffinity="1" group="2" {contact_attrs}/></default>\n'
            f'  </default>\n'
            f'  <asset>\n{materials}  </asset>\n'
            f'  <worldbody>\n'
            f'    <geom name="ground" type="plane" size="0 0 0.05" contype="1" conaffinity="1" '
            f'rgba="0.8 0.8 0.8 1" {contact_attrs}/>\n'
            f'{_nest(stance_leg, 2)}'
            f'  </worldbody>\n'
            f'  <actuator>\n{motors}  </actuator>\n'
            f'</mujoco>\n')
