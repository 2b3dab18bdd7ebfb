r"""The paper's fuzzy trunk controller on the preview walk (issue 22, item 4).

The controller is the paper's, unchanged: inputs the supporting-hip x and
the swing-ankle x, output the trunk-centroid x, all measured from the
stance ankle (through the preset's :class:`~t2biped.control.trunk.FrameMap`). On a
walk the stance ankle changes at every exchange, and so do the inputs: the
hip input jumps by about -L + (hip travel), the ankle input from +L to -L.
Three things keep the trunk target continuous:

1. **Double-support blend.** Through double support the FLC is evaluated
   twice, in the rear-foot frame (hip and front ankle from the rear ankle)
   and in the front-foot frame (hip and rear ankle from the front ankle),
   and the two world targets are blended by the plan's weight w of the front
   foot's frame (``PreviewPlan.blend``, 0 -> 1 with the load share s):

   .. math:: x_t = (1 - w)\,(x_r + f(x_h - x_r, x_f - x_r))
                   + w\,(x_f + f(x_h - x_f, x_r - x_f)),
             \quad w = s^3 (10 - 15 s + 6 s^2),

   so at the exchange (s = 1) the target is the front-frame one, which is
   the new stance frame's single-support target (in the last double
   support, whose share ends at 1/2, w = smoothstep(2 s) / 2). w is the
   quintic smoothstep of s, not s itself: a blend linear in s kinks the lean at both ends
   of double support, and the kink is an impulse of trunk acceleration
   (measured: 115 rad/s^2 on the 5 ms grid, the planned multibody ZMP
   0.15 m off the cart's); w has zero slope and curvature at both ends.
2. **Rate limit** (:data:`MAX_TRUNK_RATE`, m/s) on the world target, sample
   to sample: under noise the FLC's input noise, and at the last
   double-support sample the blend's last increment, cannot step the lean.
3. **The nominal lean in the plan.** The same blend, evaluated on the
   plan's own hip and ankles, gives the nominal lean; the plan
   (:func:`t2biped.gaits.preview.plan_preview_walk` with ``lean``) solves the
   hip so the multibody CoM, trunk leaning, stays on the cart: the planned
   ZMP does not move with the lean.

   The nominal lean is read from the *upright* plan's hip (see
   :func:`t2biped.gaits.preview._hip_and_lean` for why not the moved one).

Online (:class:`WalkTrunkControl`), at sample k the FLC reads the
*prediction* for sample k + 1 (the paper's look-ahead): the state the
controller sees (true noise-free, the estimate under noise) propagated over
one hold with the acceleration held over the previous hold,
q + v T + a T^2 / 2; its hip input is that hip less the plan's CoM
correction of sample k + 1 (plan hip - upright plan hip), so noise-free on
the plan it reads the nominal inputs exactly, and the lean is taken about
the upright plan's hip of sample k + 1, as the nominal lean is: the plan's
CoM correction is a feed-forward of the whole body, not part of the FLC's
frame. The target leans the trunk about the *planned* hip of
sample k + 1 (as :class:`t2biped.loop.stages.TrunkTarget` does on the
paper's step); the lean sets the stance and swing hip joints of the joint
reference (:func:`t2biped.control.ik_box.set_trunk_pitch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.ik_box import DEFAULT_MAX_LEAN, set_trunk_pitch, trunk_reference
from ..control.trunk import FrameMap, TrunkCompensator, paper_frame_map
from ..errors import ParameterError
from ..fuzzy import load_preset
from ..fuzzy.preset import FuzzyPreset
from ..gaits.preview import plan_preview_walk
from ..loop.registry import CONTROLLER_KINDS, controller_kind, resolve
from ..robot.params import DEFAULT_PARAMS, BipedParams

__all__ = ["MAX_TRUNK_RATE", "WALK_CONTROLLERS", "WalkTrunk", "WalkTrunkControl", "walk_trunk",
           "walk_paths"]

#: Rate limit of the world trunk-centroid target (m/s): 0.3 m/s, 7.5 mm per
#: 25 ms sample, just above the hip's fastest speed (0.27 m/s, mid double
#: support of the default gait): a lower limit would drag the trunk behind
#: the hip. Measured on the 10-step nominal plan, the blended targets step by
#: at most 5.5 mm (paper preset), 7.51 mm (walk: 9 of 599 samples over the
#: limit, by < 0.01 mm) and 10.3 mm (calibrated: 46 samples), all in double
#: support (tests/test_walk_trunk.py). A choice, not the paper's.
MAX_TRUNK_RATE = 0.3
#: Controllers of the walk: computed torque alone, or with the fuzzy trunk control.
WALK_CONTROLLERS = tuple(name for name, kind in CONTROLLER_KINDS.items() if kind.walk)


def walk_paths(plan) -> tuple[tuple[float, float], tuple[float, float]]:
    """(hip x range, swing-ankle x range) over the single supports of an upright
    plan, from the stance ankle (m): the paths a FrameMap of the paper preset centres."""
    ss = plan.phase == "single"
    hip = plan.trunk[ss, 0] - plan.base[ss, 0]
    sw = plan.ankles[ss, 1, 0] - plan.base[ss, 0]
    return (float(hip.min()), float(hip.max())), (float(sw.min()), float(sw.max()))


@dataclass
class WalkTrunk:
    """The FLC in the walk's frames: the blended world target and its lean.

    ``compensator``: x_trunk = compensator(x_hip, x_ankle), all from the
    stance ankle (m); ``max_lean`` (rad) saturates the lean
    (:func:`t2biped.control.ik_box.trunk_reference`).
    """

    compensator: Any
    params: BipedParams = DEFAULT_PARAMS
    max_lean: float = DEFAULT_MAX_LEAN
    max_rate: float = MAX_TRUNK_RATE

    def __post_init__(self) -> None:
        if not (isinstance(self.max_rate, (int, float)) and math.isfinite(self.max_rate) and self.max_rate > 0):
            raise ParameterError(f"max_trunk_rate must be a finite number > 0 (m/s), got {self.max_rate!r}")
        if not 0 < self.max_lean < math.pi / 2:
            raise ParameterError(f"max_lean must lie in (0, pi/2) rad, got {self.max_lean!r}")

    def target(self, hip_x, rear_x, front_x, blend):
        """World trunk-centroid target (m): the blend of the module doc, ``blend`` the
        front frame's weight w. Arrays broadcast; a scalar w of 0 or 1 evaluates only
        the frame it weights."""
        f = self.compensator
        hip_x, rear_x, front_x = (np.asarray(a, dtype=float) for a in (hip_x, rear_x, front_x))
        share = np.asarray(blend, dtype=float)
        if share.ndim == 0 and share == 0.0:
            return rear_x + np.asarray(f(hip_x - rear_x, front_x - rear_x), dtype=float)
        if share.ndim == 0 and share == 1.0:
            return front_x + np.asarray(f(hip_x - front_x, rear_x - front_x), dtype=float)
        rear = rear_x + np.asarray(f(hip_x - rear_x, front_x - rear_x), dtype=float)
        front = front_x + np.asarray(f(hip_x - front_x, rear_x - front_x), dtype=float)
        return (1.0 - share) * rear + share * front

    def lean(self, target_x, hip_x):
        """Absolute trunk pitch (rad) putting the trunk CoM at ``target_x`` about the hip at ``hip_x``."""
        return trunk_reference(target_x, hip_x, self.params, max_lean=self.max_lean)

    def plan_lean(self, frames: dict[str, np.ndarray]) -> np.ndarray:
        """The nominal lean on the planning grid (the ``lean`` of ``plan_preview_walk``)."""
        hip_x = frames["hip"][:, 0]
        return self.lean(self.target(hip_x, frames["stance_x"], frames["swing"][:, 0], frames["blend"]), hip_x)


@dataclass
class WalkTrunkControl:
    """Online trunk control of one walk: :meth:`__call__` gives the joint reference of sample k."""

    trunk: WalkTrunk
    plan: Any
    model: pin.Model
    data: pin.Data = field(init=False, repr=False)
    previous: float = field(default=math.nan, init=False)
    _ids: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.data = self.model.createData()
        m = self.model
        self._ids = (m.getJointId("stance_hip"), m.getJointId("stance_ankle"), m.getJointId("swing_ankle"))

    def inputs(self, q_pred: np.ndarray) -> tuple[float, float, float]:
        """World (hip x, stance ankle x, swing ankle x) of a walker configuration (m)."""
        pin.forwardKinematics(self.model, self.data, q_pred)
        hip, st, sw = (float(self.data.oMi[j].translation[0]) for j in self._ids)
        return hip, st, sw

    def __call__(self, k: int, q: np.ndarray, v: np.ndarray, a_hold: np.ndarray | None) -> dict[str, Any]:
        """Joint reference (6,) of sample k with the trunk at the FLC's lean, from the
        controller's view (q, v) (walker, 9) and the acceleration held over the last hold
        (None: the plan's acceleration of sample k). Also returns what it read and decided."""
        plan, T = self.plan, self.plan.gait.sample_time
        a = np.concatenate([plan.base_dd[k], plan.qdd[k]]) if a_hold is None else a_hold
        j = min(k + 1, len(plan) - 1)
        hip, st, sw = self.inputs(q + v * T + 0.5 * a * T * T)
        # the FLC reads the upright plan's hip plus the deviation from the plan: the
        # plan's own CoM correction for the nominal lean is not the walker's deviation
        hip -= float(plan.trunk[j, 0] - plan.hip_upright[j])
        # the prediction stays in the labels of sample k; across the exchange the
        # front frame's weight of k + 1 in those labels is 1 (the front foot carries all)
        share = 1.0 if (j > k and plan.exchange[j]) else float(plan.blend[j])
        raw = float(self.trunk.target(hip, st, sw, share))
        step = self.trunk.max_rate * T
        target = raw if math.isnan(self.previous) else min(max(raw, self.previous - step), self.previous + step)
        self.previous = target
        lean = float(self.trunk.lean(target, plan.hip_upright[j]))
        dlean = lean - float(plan.trunk[j, 2])
        return {"q_ref": set_trunk_pitch(plan.q[k], plan.trunk[k, 2] + dlean), "dlean": dlean,
                "lean": float(plan.trunk[k, 2] + dlean), "target": target, "raw_target": raw,
                "inputs": (hip - st, sw - st)}


@lru_cache(maxsize=8)
def _upright_paths(gait, params: BipedParams):

    return walk_paths(plan_preview_walk(gait, params))


def _compensator(controller: str, preset, frame_map: FrameMap | None, gait, params: BipedParams):

    if not isinstance(preset, FuzzyPreset):
        if not isinstance(preset, str):
            raise ParameterError(f"preset must be a preset name, a .toml path or a FuzzyPreset, "
                                 f"got {type(preset).__name__}")
        preset = load_preset(preset)
    flc = resolve(controller_kind(controller).flc)(preset)
    if frame_map is None:
        if preset.name == "paper":
            frame_map = paper_frame_map(*_upright_paths(gait, params), preset)
        else:
            frame_map = FrameMap()
    return TrunkCompensator(flc, frame_map)


def walk_trunk(controller: str, preset, gait, params: BipedParams, frame_map: FrameMap | None = None,
               max_lean: float = DEFAULT_MAX_LEAN, max_rate: float = MAX_TRUNK_RATE) -> WalkTrunk | None:
    """The :class:`WalkTrunk` of ``controller`` ('ctc': None) with ``preset`` (a name, a .toml
    path or a :class:`~t2biped.fuzzy.FuzzyPreset`). The ``paper`` preset (by name) is moved
    into our frames by :func:`~t2biped.control.trunk.paper_frame_map` of the walk's single-support
    hip and swing paths (the upright plan of ``gait``); every other preset is in our frames."""
    if not controller_kind(controller).walk:
        raise ParameterError(f"the preview walk runs controller {' / '.join(WALK_CONTROLLERS)} (pid: the walk's "
                             f"joints are driven by the whole-body computed torque, a PID baseline is not "
                             f"offered there), got {controller!r}")
    if not controller_kind(controller).fuzzy:
        return None
    return WalkTrunk(_compensator(controller, preset, frame_map, gait, params), params, max_lean, max_rate)
