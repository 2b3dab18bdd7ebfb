"""The numbers of a run, recomputed from its record: margins, tips, falls, steps, MSE."""

from __future__ import annotations

from typing import Any

import numpy as np

from .run_files import RunRecord
from ..loop.registry import gait_kind, plant_kind
from ..robot.zmp import margin

__all__ = ["CONTACT_EDGE_TOLERANCE", "run_metrics", "summarize"]

#: On a contact plant the CoP lies in the hull of the contact points up to the
#: solver's and the pose's rounding (1e-9 m seen): within this distance (m) of
#: a sole edge it is on the edge, not beyond it.
CONTACT_EDGE_TOLERANCE = 1e-6


def run_metrics(arrays, heel: float, toe: float, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """Margins from the true ZMP, tipping, falls and the estimation error of one run.

    The margin of each sample is taken against the record's ``support``
    interval where it has one (a contact plant: the stance sole, with the
    swing sole where that foot bears load), else against [heel, toe].
    MZSM (eq. 34) is the mean margin over the samples run (the paper's,
    so it stays comparable; a tipping run is not left out). ``tipped``: on
    the rigid plant, the true ZMP left the sole at some sample, i.e. the
    flat-foot assumption failed there (a tipping foot); on a contact plant,
    whose CoP cannot leave the sole, the stance foot lost its heel or toe
    contact (it turned about an edge); ``first_tip_sample`` is the first
    such sample (-1 if none). ``fell``: on the rigid plant, tipped or a
    physical fall (vertical reaction <= 0); on a contact plant, the
    plant's own fall criterion. ``fall_time`` (s, -1 if none).
    ``steps_walked``: whole steps completed before the fall (all of them
    for a walk that does not fall); ``mzsm_per_step`` the MZSM of each step
    run; ``impact_energy_loss`` (J) one entry per touch-down.

    MSE: the paper's (1/Nr) sum_r sum_k [x(k) - x^_r(k)]^2 is read per
    sample, (1/N) sum_k, since its Figure 4 values (~4e-4 rad^2) are below
    the 1e-3 measurement variance; ``mse_per_joint`` is that for each joint
    angle and ``mse`` their mean over the six joints.
    """
    meta = {} if meta is None else meta
    rigid = plant_kind(meta.get("plant", "rigid")).tip_is_fall
    if gait_kind(meta.get("gait_name", "paper")).double_support:
        # a walk with double support: the record's own margin in its support
        # polygon (stance sole, or the hull of both soles), and a foot planned
        # on the floor whose own CoP leaves its sole tips as well
        m = np.asarray(arrays["margin"])
        own = np.asarray(arrays["foot_margin"]) if "foot_margin" in arrays else np.zeros((len(m), 1))
        m_tip = np.minimum(m, np.nanmin(np.where(np.isfinite(own), own, np.inf), axis=1))
        outside = tip_samples = np.flatnonzero(m_tip < 0)
    else:
        if "support" in arrays:  # per sample (a contact plant measures it); else the sole of sample 0
            heel, toe = np.asarray(arrays["support"])[:, 0], np.asarray(arrays["support"])[:, 1]
        m = margin(arrays["zmp_true"][:, 0], heel, toe)
        if rigid:
            outside = tip_samples = np.flatnonzero(m < 0)
        else:
            # Measured contacts: the CoP cannot leave the loaded soles, it reaches an edge and
            # the foot turns about it. A CoP within CONTACT_EDGE_TOLERANCE of an edge is on it.
            outside = np.flatnonzero(m < -CONTACT_EDGE_TOLERANCE)
            flat = np.asarray(arrays["heel_contact"], bool) & np.asarray(arrays["toe_contact"], bool) \
                if "heel_contact" in arrays else np.ones(len(m), bool)
            tip_samples = np.flatnonzero(~flat)
    err2 = (arrays["x_true"][:, :6] - arrays["x_est"][:, :6]) ** 2
    per_joint = err2.mean(axis=0)
    tipped = bool(tip_samples.size)
    first_tip = int(tip_samples[0]) if tipped else -1
    physical = bool(meta.get("physical_fall", False))
    t = np.asarray(arrays["t"])
    if rigid:
        fell = tipped or physical
        fall_time = float(t[first_tip]) if tipped else float(meta.get("physical_fall_time", -1.0))
    else:
        fell = physical
        fall_time = float(meta.get("physical_fall_time", -1.0)) if physical else -1.0
    step_index = np.asarray(arrays["step_index"]) if "step_index" in arrays else np.zeros(len(t), dtype=int)
    steps = int(meta.get("steps", 1))
    if fell:
        fall_sample = first_tip if (tipped and rigid) else len(t) - 1
        steps_walked = int(step_index[fall_sample]) if len(t) else 0
    else:
        steps_walked = steps if meta.get("planned_samples", len(t)) == len(t) else int(step_index[-1])
    per_step = [float(m[step_index == s].mean()) for s in range(int(step_index.max()) + 1)] if len(t) else []
    clearance = arrays["swing_clearance"] if "swing_clearance" in arrays else np.array([np.nan])
    pitch = arrays["foot_pitch"] if "foot_pitch" in arrays else np.zeros(1)
    return {"mzsm": float(m.mean()), "min_margin": float(m.min()),
            "samples_outside": int(outside.size), "tipped": tipped, "first_tip_sample": first_tip,
            "min_swing_clearance": float(np.min(clearance)), "fell": bool(fell), "fall_time": fall_time,
            "physical_fall": physical, "max_foot_pitch": float(np.max(np.abs(pitch))),
            "completed": int(len(t)) == int(meta.get("planned_samples", len(t))),
            "steps_walked": steps_walked, "mzsm_per_step": per_step,
            "impact_energy_loss": [e for e in meta.get("impact_energy_loss", []) if e is not None],
            "mse": float(per_joint.mean()), "mse_per_joint": per_joint.tolist()}


def summarize(record: RunRecord) -> dict[str, Any]:
    """The numbers a user looks at first, recomputed from the record's arrays."""
    return run_metrics(record, record.meta["heel_x"], record.meta["toe_x"], record.meta)
