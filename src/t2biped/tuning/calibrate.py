"""The ``calibrated`` fuzzy preset: Table 2's structure fitted to our robot.

The paper's sets were hand-tuned for its robot and frames. This module
derives a preset for ours by a reproducible procedure (``t2biped
calibrate`` rewrites ``fuzzy/presets/calibrated.toml``; a test checks the
shipped file equals what the procedure gives):

1. Nominal gait (noise-free plan). At every sample k take the ZMP of the
   upright plan and clip it into [heel + d, toe - d] (d = TARGET_MARGIN);
   find the trunk lean theta*(k) that moves the ZMP of the planned motion
   (planned q, qd, qdd, the lean held still) there, by Brent's method on
   [-max_lean, max_lean]; the target trunk centroid is
   x*(k) = x_hip(k) + l_c sin theta*(k). The smallest correction that keeps
   a margin d, rather than centring the ZMP: centring a 0.10 m hip travel
   on a 0.10 m sole would swing the trunk through +/-0.5 rad.
2. Inputs: the paper's hip and ankle sets moved into our frames by the
   paper FrameMap (same sigmas and widths); the rule table is Table 2.
3. Output: the nine consequent centres c are fitted by bounded least
   squares on the type-1 rule basis, min ||A c - x*||^2 + lam ||c - c0||^2
   subject to c non-decreasing (Table 2's ES < US < ... < EB), where
   A[k, g] is the normalized firing of the rules whose consequent is g and
   c0 are the paper's centres moved by the FrameMap (the prior for labels
   the nominal gait barely fires). Each set keeps the paper's interval
   half-width.
4. Closed-loop refinement (REFINEMENTS passes): simulate the noise-free
   T2FLC loop with the fitted preset, and move each sample's target by
   half the remaining ZMP error scaled by the robot's mass over the
   trunk's, x*(k) -= 0.5 (m / m_trunk) (x_zmp(k) - goal(k)), then refit;
   keep the pass with the largest minimum margin (then MZSM). Step 1 holds
   the lean still; the loop's lean rate and tracking lag move the ZMP too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.optimize import brentq, lsq_linear

from ..control.trunk import FrameMap, paper_frame_map, set_centres
from ..fuzzy import T2FLC, load_preset
from ..fuzzy.preset import PRESET_DIR
from ..gaits.paper_step import GaitParams, plan_step, set_trunk_pitch
from ..records.safe_files import atomic_write, check_output_path
from ..robot.model import landmarks, stance_model
from ..robot.params import BipedParams
from ..robot.zmp import zmp
from ..sim import SimConfig, simulate

__all__ = ["RIDGE", "TARGET_MARGIN", "REFINEMENTS", "REFINEMENT_GAIN", "trunk_targets", "rule_basis", "fit_centres",
           "calibrated_preset_dict", "to_toml", "write_calibrated"]

#: Ridge weight of the prior c0 in the consequent fit (m^2 per m^2).
RIDGE = 1e-2
#: Margin d (m) the calibration asks the nominal gait's ZMP to keep.
TARGET_MARGIN = 0.02
#: Closed-loop refinement passes (step 4) and the damping of each.
REFINEMENTS = 8
REFINEMENT_GAIN = 0.5


def trunk_targets(gait: GaitParams | None = None, params: BipedParams | None = None,
                  target_margin: float = TARGET_MARGIN) -> dict[str, np.ndarray]:
    """Per-sample hip x, swing-ankle x, and the trunk-centroid x that keeps the
    ZMP at least ``target_margin`` inside the sole (m); see the module doc."""
    gait = GaitParams() if gait is None else gait
    params = BipedParams() if params is None else params
    model = stance_model(params)
    data = model.createData()
    plan = plan_step(gait, params)
    marks = landmarks(model, data, plan.q[0])
    heel, toe = marks["heel"][0], marks["toe"][0]
    l_c = params.trunk_com_fraction * params.trunk_length
    targets = np.empty(plan.t.shape[0])
    goals = np.empty(plan.t.shape[0])
    for k in range(plan.t.shape[0]):
        def zmp_x(lean: float) -> float:
            return zmp(model, data, set_trunk_pitch(plan.q[k], lean), plan.qd[k], plan.qdd[k])[0]

        goal = goals[k] = float(np.clip(zmp_x(0.0), heel + target_margin, toe - target_margin))
        lo, hi = -gait.max_lean, gait.max_lean
        f_lo, f_hi = zmp_x(lo) - goal, zmp_x(hi) - goal
        if f_lo * f_hi < 0:
            lean = brentq(lambda th: zmp_x(th) - goal, lo, hi, xtol=1e-13)
        else:  # out of reach: lean as far as helps
            lean = lo if abs(f_lo) < abs(f_hi) else hi
        targets[k] = plan.hip[k, 0] + l_c * np.sin(lean)
    return {"x_hip": plan.hip[:, 0].copy(), "x_ankle": plan.swing_ankle[:, 0].copy(), "x_trunk": targets,
            "zmp_goal": goals}


def _shifted(var, shift: float) -> dict:
    return {"sigma": var.sigma, "universe": [var.universe[0] + shift, var.universe[1] + shift],
            "sets": {label: [m1 + shift, m2 + shift] for label, m1, m2 in var.sets}}


def rule_basis(x_hip: np.ndarray, x_ankle: np.ndarray, hip: dict, ankle: dict, paper) -> np.ndarray:
    """A[k, g]: normalized type-1 firing of the rules whose consequent is the g-th output label."""
    out_labels = [label for label, _, _ in paper.trunk.sets]
    table = paper.rule_table()

    def mids(var: dict) -> np.ndarray:
        return np.array([(a + b) / 2 for a, b in var["sets"].values()])

    fh = np.exp(-0.5 * ((x_hip[:, None] - mids(hip)[None, :]) / hip["sigma"]) ** 2)
    fa = np.exp(-0.5 * ((x_ankle[:, None] - mids(ankle)[None, :]) / ankle["sigma"]) ** 2)
    A = np.zeros((x_hip.shape[0], len(out_labels)))
    for a, ankle_label in enumerate(ankle["sets"]):
        for h in range(len(hip["sets"])):
            A[:, out_labels.index(table[ankle_label][h])] += fh[:, h] * fa[:, a]
    A /= A.sum(axis=1, keepdims=True)
    return A


def fit_centres(A: np.ndarray, rhs: np.ndarray, c0: np.ndarray, ridge: float) -> np.ndarray:
    """Non-decreasing consequent centres c minimizing ||A c - rhs||^2 + ridge ||c - c0||^2."""
    # c = L delta with L lower-triangular ones: delta_0 free, delta_i >= 0
    # makes c non-decreasing; ridge rows pull c toward c0.
    n = A.shape[1]
    L = np.tril(np.ones((n, n)))
    design = np.vstack([A @ L, np.sqrt(ridge) * L])
    rhs = np.concatenate([rhs, np.sqrt(ridge) * c0])
    lower = np.r_[-np.inf, np.zeros(n - 1)]
    return L @ lsq_linear(design, rhs, bounds=(lower, np.full(n, np.inf)), tol=1e-12).x


def _fit_consequents(target: dict, hip: dict, ankle: dict, paper, c0: np.ndarray,
                     ridge: float) -> np.ndarray:
    """Step 3: non-decreasing consequent centres by bounded ridge least squares."""
    return fit_centres(rule_basis(target["x_hip"], target["x_ankle"], hip, ankle, paper), target["x_trunk"],
                       c0, ridge)


def _preset(hip: dict, ankle: dict, paper, fm: FrameMap, centres: np.ndarray) -> dict:
    half = np.array([(m2 - m1) / 2 for _, m1, m2 in paper.trunk.sets])
    labels = [label for label, _, _ in paper.trunk.sets]
    lo_u, hi_u = paper.trunk.universe
    trunk = {"sigma": paper.trunk.sigma,
             "universe": [float(min(lo_u + fm.trunk_shift, centres[0] - half[0])),
                          float(max(hi_u + fm.trunk_shift, centres[-1] + half[-1]))],
             "sets": {label: [float(c - w), float(c + w)] for label, c, w in zip(labels, centres, half)}}
    table = paper.rule_table()
    return {
        "name": "calibrated",
        "description": "Table 2's rules, consequents fitted so the nominal gait keeps a ZMP margin "
                       "(t2biped.tuning.calibrate)",
        "frames": {"hip": "stance hip x from the stance ankle", "ankle": "swing ankle x from the stance ankle",
                   "trunk": "trunk centroid x from the stance ankle"},
        "inputs": {"hip": hip, "ankle": ankle},
        "output": {"trunk": trunk},
        "rules": {label: list(table[label]) for label in ankle["sets"]},
    }


def calibrated_preset_dict(gait: GaitParams | None = None, params: BipedParams | None = None,
                           ridge: float = RIDGE, refinements: int = REFINEMENTS) -> dict:
    """The calibrated preset as a dict in the fuzzy preset schema (our frames)."""

    gait = GaitParams() if gait is None else gait
    params = BipedParams() if params is None else params
    paper = load_preset("paper")
    fm: FrameMap = paper_frame_map((gait.hip_start, gait.hip_end), (gait.swing_start, gait.swing_end), paper)
    hip = _shifted(paper.hip, -fm.hip_shift)
    ankle = _shifted(paper.ankle, -fm.ankle_shift)
    c0 = set_centres(paper, "trunk") + fm.trunk_shift
    target = trunk_targets(gait, params)
    preset = _preset(hip, ankle, paper, fm, _fit_consequents(target, hip, ankle, paper, c0, ridge))
    config = SimConfig(controller="t2flc", estimator="none", process_noise=0.0, measurement_noise=0.0,
                       gait=gait, biped=params)
    gain = REFINEMENT_GAIN * params.total_mass / params.trunk_mass
    best, best_score = preset, (-np.inf, -np.inf)
    for _ in range(refinements + 1):
        record = simulate(config, 0, compensator=T2FLC.from_dict(preset))
        margins = record.margin
        score = (float(margins.min()), float(margins.mean()))
        if score > best_score:
            best, best_score = preset, score
        target["x_trunk"] = target["x_trunk"] - gain * (record.zmp_true[:, 0] - target["zmp_goal"])
        preset = _preset(hip, ankle, paper, fm, _fit_consequents(target, hip, ankle, paper, c0, ridge))
    return best


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(round(float(value), 12))


def to_toml(preset: dict) -> str:
    """TOML text of a preset dict (the small subset the schema needs)."""
    lines = ["# Generated by `t2biped calibrate` (t2biped.tuning.calibrate); do not edit by hand.",
             "# Procedure: see the module docstring of t2biped/tuning/calibrate.py.", ""]
    lines += [f"name = {_toml_value(preset['name'])}", f"description = {_toml_value(preset['description'])}", ""]
    lines += ["[frames]"] + [f"{k} = {_toml_value(v)}" for k, v in preset["frames"].items()] + [""]
    for section, variables in (("inputs", preset["inputs"]), ("output", preset["output"])):
        for name, var in variables.items():
            lines += [f"[{section}.{name}]", f"sigma = {_toml_value(var['sigma'])}",
                      f"universe = {_toml_value(var['universe'])}", "", f"[{section}.{name}.sets]"]
            lines += [f"{label} = {_toml_value(mm)}" for label, mm in var["sets"].items()] + [""]
    lines += ["[rules]"] + [f"{label} = {_toml_value(row)}" for label, row in preset["rules"].items()]
    return "\n".join(lines) + "\n"


def write_calibrated(path: str | Path | None = None) -> Path:
    """Write the calibrated preset (default: the shipped file), atomically.

    The path is checked before the (long) calibration: a directory, a
    missing folder or a non-regular file (a FIFO, ``/dev/null``) raises
    :class:`~t2biped.errors.PathError`. A failed write leaves the old file
    and no temporary file, and its ``OSError`` names ``path``.
    """
    target = check_output_path(path if path is not None else PRESET_DIR / "calibrated.toml",
                               "preset file")
    text = to_toml(calibrated_preset_dict())
    return atomic_write(target, text, what="preset file")
