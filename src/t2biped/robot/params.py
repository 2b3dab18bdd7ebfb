"""Physical parameters of the 7-link biped: the paper's Table 1 plus every
assumption the paper leaves open, each a named and documented field.

Table 1 of Wang et al. (2013), read as (length m, mass kg, inertia kg m^2):

======  ======  =====  ========
link    length  mass   inertia
======  ======  =====  ========
trunk   0.175   1.060  0.01623
thigh   0.130   0.075  0.00063
shank   0.130   0.075  0.00037
foot    0.020   0.060  0.00001
======  ======  =====  ========

Total mass 1.06 + 2 (0.075 + 0.075 + 0.060) = 1.48 kg. The foot's 0.020 m is
read as the ankle height (sole to ankle axis). The inertias are taken as
given, about each link's centre of mass and the pitch (y) axis; they are not
uniform-rod values (a 0.175 m, 1.06 kg rod would have 0.0027 kg m^2).

Everything else (sole, CoM offsets, widths, limits) is our choice, chosen to
make physical sense for a 1.48 kg robot, and documented field by field.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from ..errors import ParameterError

#: Fields that must be strictly positive (lengths, masses, display sizes).
_POSITIVE = (
    "trunk_length", "thigh_length", "shank_length", "ankle_height",
    "trunk_mass", "thigh_mass", "shank_mass", "foot_mass",
    "heel_length", "toe_length",
    "trunk_depth", "trunk_width", "leg_depth", "leg_width", "foot_width",
    "joint_effort_limit", "joint_velocity_limit", "gravity",
)
#: Fields that must be non-negative (inertias, offsets that may be zero).
_NON_NEGATIVE = (
    "trunk_inertia", "thigh_inertia", "shank_inertia", "foot_inertia",
    "hip_half_width",
)
#: Fields that are (lower, upper) pairs.
_PAIRS = ("hip_limits", "knee_limits", "ankle_limits")
#: Fields that are fractions of a link length, in [0, 1].
_FRACTIONS = ("trunk_com_fraction", "thigh_com_fraction", "shank_com_fraction")


@dataclass(frozen=True)
class BipedParams:
    """Geometry and inertia of the 7-link sagittal biped (SI units).

    Frames: x forward, z up, pitch about +y (positive pitch turns +z toward
    +x). Each link frame sits on its proximal joint axis in the trunk-rooted
    chain (trunk frame at the hip axis, thigh at the hip, shank at the knee,
    foot at the ankle).
    """

    # --- Table 1 -------------------------------------------------------
    trunk_length: float = 0.175
    """Hip axis to top of trunk (m). Table 1."""
    thigh_length: float = 0.130
    """Hip axis to knee axis (m). Table 1."""
    shank_length: float = 0.130
    """Knee axis to ankle axis (m). Table 1."""
    ankle_height: float = 0.020
    """Sole to ankle axis (m). Table 1's foot length, read as ankle height."""
    trunk_mass: float = 1.060
    """Trunk mass (kg). Table 1."""
    thigh_mass: float = 0.075
    """Mass of one thigh (kg). Table 1."""
    shank_mass: float = 0.075
    """Mass of one shank (kg). Table 1."""
    foot_mass: float = 0.060
    """Mass of one foot (kg). Table 1."""
    trunk_inertia: float = 0.01623
    """Trunk pitch inertia about its CoM (kg m^2). Table 1."""
    thigh_inertia: float = 0.00063
    """Thigh pitch inertia about its CoM (kg m^2). Table 1."""
    shank_inertia: float = 0.00037
    """Shank pitch inertia about its CoM (kg m^2). Table 1."""
    foot_inertia: float = 0.00001
    """Foot pitch inertia about its CoM (kg m^2). Table 1."""

    # --- assumptions the paper leaves open -------------------------------
    heel_length: float = 0.03
    """Ankle axis to heel, along -x (m). Assumption: the sole spans
    [-heel_length, +toe_length] about the ankle; a 0.10 m sole for a
    0.28 m leg, ankle 30 % from the heel, as on human-like small bipeds."""
    toe_length: float = 0.07
    """Ankle axis to toe, along +x (m). Assumption (see heel_length)."""
    trunk_com_fraction: float = 0.5
    """Trunk CoM height above the hip axis, as a fraction of trunk_length.
    Assumption: the paper gives no CoM offsets; mid-link."""
    thigh_com_fraction: float = 0.5
    """Thigh CoM distance below the hip, fraction of thigh_length. Mid-link."""
    shank_com_fraction: float = 0.5
    """Shank CoM distance below the knee, fraction of shank_length. Mid-link."""
    foot_com_x: float = 0.02
    """Foot CoM ahead of the ankle axis (m): the middle of the default sole,
    (toe_length - heel_length) / 2. Its height is half the ankle height."""
    hip_half_width: float = 0.04
    """Lateral (y) distance of each hip from the trunk's mid-plane (m).
    Pitch axes are parallel to y, so this changes nothing in the sagittal
    dynamics or the x ZMP; it places the legs apart for display and gives
    the y ZMP its (uncontrolled, lateral) meaning."""
    trunk_depth: float = 0.06
    """Trunk box size along x, display and collision only (m)."""
    trunk_width: float = 0.10
    """Trunk box size along y, display and collision only (m)."""
    leg_depth: float = 0.025
    """Thigh and shank box size along x, display only (m)."""
    leg_width: float = 0.02
    """Thigh and shank box size along y, display only (m)."""
    foot_width: float = 0.04
    """Foot box size along y, display only (m)."""
    hip_limits: tuple[float, float] = (-1.5, 1.5)
    """Hip joint range in the trunk-rooted chain (rad)."""
    knee_limits: tuple[float, float] = (0.0, 2.5)
    """Knee range in the trunk-rooted chain (rad). Positive = flexion
    (shank rotates back, knee points forward)."""
    ankle_limits: tuple[float, float] = (-1.0, 1.0)
    """Ankle range in the trunk-rooted chain (rad)."""
    joint_effort_limit: float = 20.0
    """Torque limit written to the URDF (N m); not enforced by the dynamics."""
    joint_velocity_limit: float = 30.0
    """Velocity limit written to the URDF (rad/s); not enforced."""
    gravity: float = 9.81
    """Magnitude of gravity along -z (m/s^2)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, tuple):
                # A pair field: a (lower, upper) tuple. Lists are accepted (and
                # stored as tuples, so the params stay hashable); anything of
                # another length gets a message naming the field, not the bare
                # ValueError of tuple unpacking.
                n = len(f.default)
                if isinstance(value, list):
                    value = tuple(value)
                    object.__setattr__(self, f.name, value)
                if not isinstance(value, tuple) or len(value) != n:
                    got = f"{len(value)} item(s)" if isinstance(value, tuple) else type(value).__name__
                    raise ParameterError(f"BipedParams.{f.name} must be a tuple of {n} numbers "
                                         f"(lower, upper), got {value!r} ({got})")
                items = value
            elif isinstance(value, (tuple, list)):
                raise ParameterError(f"BipedParams.{f.name} must be a number, got {value!r}")
            else:
                items = (value,)
            for item in items:
                if isinstance(item, bool) or not isinstance(item, (int, float)):
                    raise ParameterError(f"BipedParams.{f.name} must be a number, got {item!r}")
                if not math.isfinite(item):
                    raise ParameterError(f"BipedParams.{f.name} must be finite, got {item!r}")
        for name in _POSITIVE:
            if getattr(self, name) <= 0:
                raise ParameterError(f"BipedParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0:
                raise ParameterError(f"BipedParams.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in _FRACTIONS:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ParameterError(f"BipedParams.{name} must lie in [0, 1], got {getattr(self, name)!r}")
        for name in _PAIRS:
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ParameterError(f"BipedParams.{name} must be (lower, upper) with lower < upper, got {(lo, hi)!r}")
        if not -self.heel_length <= self.foot_com_x <= self.toe_length:
            raise ParameterError(
                f"BipedParams.foot_com_x must lie on the sole [-heel_length, toe_length], got {self.foot_com_x!r}")

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot (kg): 1.48 with Table 1."""
        return self.trunk_mass + 2.0 * (self.thigh_mass + self.shank_mass + self.foot_mass)

    @property
    def leg_length(self) -> float:
        """Hip axis to sole with the leg straight (m)."""
        return self.thigh_length + self.shank_length + self.ankle_height

    @property
    def sole_length(self) -> float:
        """Heel to toe (m)."""
        return self.heel_length + self.toe_length

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists) for JSON headers of run records."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "BipedParams":
        """Inverse of :meth:`to_dict`; unknown keys raise ParameterError."""
        reject_unknown_fields(cls, values)
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items()})

    def replace(self, **changes: Any) -> "BipedParams":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


DEFAULT_PARAMS = BipedParams()


def reject_unknown_fields(cls: type, values: dict[str, Any]) -> None:
    """Raise ParameterError naming any key of ``values`` that is not a field
    of the dataclass ``cls`` (a typo must not silently drop a setting)."""
    unknown = set(values) - {f.name for f in fields(cls)}
    if unknown:
        raise ParameterError(f"unknown {cls.__name__} field(s): {sorted(unknown)}")
