"""The trunk compensator: a fuzzy controller placed in our model's frames.

The fuzzy sets of a preset are defined in the frames their author chose.
The paper never states its frames; FACTS.md reads y_hip and y_ankle from
the swing foot's lift-off ankle (0.1 m behind the stance ankle) and y_trunk
from the stance ankle, since Table 2 makes y_trunk track y_hip - 0.1 m.
Our frames are all measured from the stance ankle, and our hip path is
centred on our sole, not where the paper's universe sits. A
:class:`FrameMap` states the shift between the two, openly:

    y_hip_preset   = x_hip   + hip_shift
    y_ankle_preset = x_ankle + ankle_shift
    x_trunk        = y_trunk_preset + trunk_shift

For the ``paper`` preset (:func:`paper_frame_map`): ankle_shift = minus
the lift-off x (0.1 m by default: the lift-off frame, which puts our 0.2 m
swing exactly on the paper's ankle universe), hip_shift centres the paper's hip sets on our hip path,
and trunk_shift = 0.1 m - hip_shift keeps the paper's relation "trunk
tracks hip": y_trunk = y_hip - 0.1 maps to x_trunk = x_hip (upright).
The ``calibrated`` preset is written in our frames (identity map).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..fuzzy import load_preset

#: Distance (m) from the paper's (read) input frame, the lift-off ankle, to
#: the stance ankle: Table 2's y_trunk ~ y_hip - 0.1 m.
PAPER_FRAME_OFFSET = 0.1


@dataclass(frozen=True)
class FrameMap:
    """Shifts (m) from our stance-ankle frame to a preset's frames (see module doc)."""

    hip_shift: float = 0.0
    ankle_shift: float = 0.0
    trunk_shift: float = 0.0

    def __post_init__(self) -> None:
        for name in ("hip_shift", "ankle_shift", "trunk_shift"):
            if not np.isfinite(getattr(self, name)):
                raise ParameterError(f"FrameMap.{name} must be finite")


def set_centres(preset, variable: str) -> np.ndarray:
    """Mid-means (m1 + m2) / 2 of a preset variable's sets ('hip', 'ankle'
    or 'trunk'), in file order."""
    return np.array([(m1 + m2) / 2 for _, m1, m2 in getattr(preset, variable).sets])


def paper_frame_map(hip_path: tuple[float, float], swing_path: tuple[float, float],
                    preset=None) -> FrameMap:
    """Frame map of the ``paper`` preset for a gait with the given hip and
    swing-ankle x ranges (m, stance-ankle frame): centre the paper's hip
    sets on our hip path, read the ankle in the lift-off frame."""

    preset = load_preset("paper") if preset is None else preset
    hip = set_centres(preset, "hip")
    hip_shift = 0.5 * (hip[0] + hip[-1]) - 0.5 * (hip_path[0] + hip_path[1])
    ankle_shift = -swing_path[0]  # measured from the lift-off ankle
    return FrameMap(hip_shift=hip_shift, ankle_shift=ankle_shift,
                    trunk_shift=PAPER_FRAME_OFFSET - hip_shift)


class TrunkCompensator:
    """x_trunk = FrameMap^-1(flc(FrameMap(x_hip), FrameMap(x_ankle))) (m)."""

    def __init__(self, flc, frame_map: FrameMap = FrameMap()):
        self.flc = flc
        self.frame_map = frame_map

    def __call__(self, x_hip: np.ndarray | float, x_ankle: np.ndarray | float) -> np.ndarray:
        fm = self.frame_map
        y = self.flc(np.asarray(x_hip) + fm.hip_shift, np.asarray(x_ankle) + fm.ankle_shift)
        return np.asarray(y) + fm.trunk_shift
