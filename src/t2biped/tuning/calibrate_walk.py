r"""The ``walk`` fuzzy preset: :mod:`t2biped.tuning.calibrate`'s procedure re-run on the preview walk.

``t2biped calibrate --gait preview`` rewrites ``fuzzy/presets/walk.toml``;
``tests/test_walk_trunk_preset.py`` checks the shipped file is what this
procedure gives. The steps of :mod:`t2biped.tuning.calibrate`, on the walk
(:func:`t2biped.gaits.preview.plan_preview_walk`, ``WALK_STEPS`` steps of
the default preview gait):

1. Nominal gait: the upright, noise-free plan. At every sample k the ZMP of
   the planned multibody motion (:func:`t2biped.robot.zmp.zmp` on the stance model,
   planned q, qd, qdd) is clipped into the support polygon shrunk by
   d = ``TARGET_MARGIN`` (the stance sole, or the hull of both soles in
   double support); the lean theta*(k) that moves that ZMP there (legs as
   planned, the lean held still, Brent's method on [-max_lean, max_lean])
   gives the world target x*(k) = x_hip(k) + l_c sin theta*(k).
2. Inputs: the paper's hip and ankle sets moved into our frames by the
   paper FrameMap of the walk's single-support hip and swing paths
   (:func:`t2biped.walk.trunk.walk_paths`); the rules are Table 2.
3. Output: the nine consequent centres fitted by the same bounded ridge
   least squares (:func:`t2biped.tuning.calibrate.fit_centres`), on the walk's
   *blended* controller (:mod:`t2biped.walk.trunk`): the type-1 basis row
   of sample k is (1 - w) A(rear frame) + w A(front frame), w the blend
   weight of the plan's load share, and its right-hand side
   x*(k) - (1 - w) x_rear - w x_front
   (the blend is linear in the centres).
4. Closed-loop refinement (``WALK_REFINEMENTS`` passes): walk the T2FLC
   with the fitted preset, noise-free on ``WALK_PLANT``, move each walked
   sample's target by x*(k) -= 0.5 (m / m_trunk) (zmp(k) - goal(k)) (the
   measured total CoP), refit; keep the pass with the most steps walked,
   then the largest minimum margin, then MZSM. A preset whose lean puts the
   plan's legs out of reach counts as no step walked.

With the nominal lean fed into the CoM plan, a target change that the plan
compensates cannot move the planned ZMP; what the refinement can move is
the ZMP of the lean's angular momentum and of the tracking: the
refinement's effect is small by construction (``docs/walking.md``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from ..control.ik_box import DEFAULT_MAX_LEAN, set_trunk_pitch
from ..control.trunk import paper_frame_map, set_centres
from ..errors import ParameterError
from ..fuzzy import load_preset, preset_from_dict
from ..fuzzy.preset import PRESET_DIR
from ..gaits.preview import PreviewGaitParams, plan_preview_walk
from ..records.safe_files import atomic_write, check_output_path
from ..robot.model import stance_model
from ..robot.params import BipedParams
from ..robot.zmp import zmp
from ..walk.loop import walk_preview
from ..walk.trunk import walk_paths
from .calibrate import REFINEMENT_GAIN, RIDGE, TARGET_MARGIN, _preset, _shifted, fit_centres, rule_basis, to_toml

__all__ = ["WALK_STEPS", "WALK_REFINEMENTS", "WALK_PLANT", "walk_trunk_targets", "walk_preset_dict",
           "write_walk_preset"]

#: Steps of the calibration walk: the first two steps and one steady step, the
#: last with its stop; the inputs repeat every step from the second on.
WALK_STEPS = 3
#: Closed-loop refinement passes on the walk (few: each is a walk).
WALK_REFINEMENTS = 2
#: Plant of the refinement walks (deterministic, the faster).
WALK_PLANT = "rigid"


def walk_trunk_targets(plan, params: BipedParams, target_margin: float = TARGET_MARGIN,
                       max_lean: float = DEFAULT_MAX_LEAN) -> dict[str, np.ndarray]:
    """Step 1 on an upright preview plan: world hip x, rear/front ankle x, load share,
    blend weight, the target trunk-centroid x and the ZMP goal of every sample (m)."""
    model = stance_model(params)
    data = model.createData()
    l_c = params.trunk_com_fraction * params.trunk_length
    n = len(plan)
    targets, goals = np.empty(n), np.empty(n)
    for k in range(n):
        x0 = plan.base[k, 0]

        def zmp_x(lean: float) -> float:
            return x0 + zmp(model, data, set_trunk_pitch(plan.q[k], lean), plan.qd[k], plan.qdd[k])[0]

        lo, hi = plan.support[k]
        goal = goals[k] = float(np.clip(zmp_x(0.0), lo + target_margin, hi - target_margin))
        f_lo, f_hi = zmp_x(-max_lean) - goal, zmp_x(max_lean) - goal
        if f_lo * f_hi < 0:
            lean = brentq(lambda th: zmp_x(th) - goal, -max_lean, max_lean, xtol=1e-13)
        else:  # out of reach: lean as far as helps
            lean = -max_lean if abs(f_lo) < abs(f_hi) else max_lean
        targets[k] = plan.trunk[k, 0] + l_c * np.sin(lean)
    return {"x_hip": plan.trunk[:, 0].copy(), "x_rear": plan.base[:, 0].copy(),
            "x_front": plan.ankles[:, 1, 0].copy(), "blend": plan.blend.copy(), "x_trunk": targets,
            "zmp_goal": goals}


def _fit(target: dict, hip: dict, ankle: dict, paper, c0: np.ndarray, ridge: float) -> np.ndarray:
    """Step 3: the blended basis and right-hand side, then the shared bounded fit."""
    h, r, f, s = target["x_hip"], target["x_rear"], target["x_front"], target["blend"][:, None]
    A = (1 - s) * rule_basis(h - r, f - r, hip, ankle, paper) + s * rule_basis(h - f, r - f, hip, ankle, paper)
    rhs = target["x_trunk"] - (1 - s[:, 0]) * r - s[:, 0] * f
    return fit_centres(A, rhs, c0, ridge)


def _walk_dict(hip, ankle, paper, fm, centres) -> dict:
    d = _preset(hip, ankle, paper, fm, centres)
    d["name"] = "walk"
    d["description"] = ("Table 2's rules, consequents fitted on the preview walk so its nominal ZMP keeps a "
                        "margin (t2biped.tuning.calibrate_walk)")
    return d


def _score(gait, params: BipedParams, preset: dict, plant: str):
    """(steps walked, min margin, MZSM) of the noise-free T2FLC walk, and its arrays (None: no plan)."""

    try:
        r = walk_preview(gait, plant, params, controller="t2flc", preset=preset_from_dict(preset))
    except ParameterError:  # the lean needs a hip out of the legs' reach
        return (-1, -np.inf, -np.inf), None
    s = r.summary
    return (int(s["steps_walked"]), float(s["min_margin"]), float(s["mzsm"])), r.arrays


def walk_preset_dict(gait=None, params: BipedParams | None = None, ridge: float = RIDGE,
                     refinements: int = WALK_REFINEMENTS, plant: str = WALK_PLANT) -> dict:
    """The ``walk`` preset as a dict in the fuzzy preset schema (our frames)."""

    gait = PreviewGaitParams(steps=WALK_STEPS) if gait is None else gait
    params = BipedParams() if params is None else params
    paper = load_preset("paper")
    plan = plan_preview_walk(gait, params)
    fm = paper_frame_map(*walk_paths(plan), paper)
    hip, ankle = _shifted(paper.hip, -fm.hip_shift), _shifted(paper.ankle, -fm.ankle_shift)
    c0 = set_centres(paper, "trunk") + fm.trunk_shift
    target = walk_trunk_targets(plan, params)
    preset = _walk_dict(hip, ankle, paper, fm, _fit(target, hip, ankle, paper, c0, ridge))
    gain = REFINEMENT_GAIN * params.total_mass / params.trunk_mass
    best, best_score = preset, None
    for _ in range(refinements + 1):
        score, arrays = _score(gait, params, preset, plant)
        if best_score is None or score > best_score:
            best, best_score = preset, score
        if arrays is None:
            break
        n = arrays["zmp_true"].shape[0]
        err = np.nan_to_num(arrays["zmp_true"][:, 0] - target["zmp_goal"][:n])
        target["x_trunk"][:n] = target["x_trunk"][:n] - gain * err
        preset = _walk_dict(hip, ankle, paper, fm, _fit(target, hip, ankle, paper, c0, ridge))
    return best


def write_walk_preset(path: str | Path | None = None) -> Path:
    """Write the ``walk`` preset (default: the shipped file), atomically; the path is checked first."""
    target = check_output_path(path if path is not None else PRESET_DIR / "walk.toml", "preset file")
    text = to_toml(walk_preset_dict()).replace("t2biped/tuning/calibrate.py", "t2biped/tuning/calibrate_walk.py")
    return atomic_write(target, text, what="preset file")
