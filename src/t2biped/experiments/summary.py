"""The per-run numbers the experiments aggregate, taken from a run record (one light module: the
grid, the store and the replay runs all read it)."""

from __future__ import annotations

from typing import Any

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

__all__ = ["SUMMARY_KEYS", "WALK_METRIC_KEYS", "summary_from_record"]

#: The walk metrics a preview-gait run adds to its summary, under "walk" (from the record's
#: ``meta["walk"]``, :func:`t2biped.walk.loop.walk_preview`): SI units, pitch in degrees.
WALK_METRIC_KEYS = ("steps_walked", "steps_planned", "fell", "fall_time", "fall_cause", "distance", "speed",
                    "min_margin_single", "min_margin", "mzsm", "min_foot_margin_double",
                    "max_flat_foot_pitch_deg", "min_swing_clearance", "scuffs", "early_contacts",
                    # a walk under noise (estimator rows): the NEES's mean and share of samples in its band
                    "nees_mean", "nees_in_band")

#: Keys of a successful simulate-run's summary (all deterministic in the seed).
SUMMARY_KEYS = ("mzsm", "min_margin", "samples_outside", "n_samples", "frac_outside",
                "tipped", "first_tip_sample", "min_swing_clearance", "fell", "fall_time",
                "physical_fall", "max_foot_pitch", "completed", "steps_walked", "mzsm_per_step",
                "impact_energy_loss",
                "mse", "mse_per_joint", "estimator_recoveries")


def summary_from_record(record: Any) -> dict[str, Any]:
    """The per-run numbers the experiments aggregate, from a run record.

    Recomputed from the record's arrays (``t2biped.sim.summarize``), so a
    saved record gives back exactly the summary the runner kept.
    """
    from ..sim import summarize

    s = summarize(record)
    n = int(record.n_samples)
    out = {
        "mzsm": float(s["mzsm"]),
        "min_margin": float(s["min_margin"]),
        "samples_outside": int(s["samples_outside"]),
        "n_samples": n,
        "frac_outside": int(s["samples_outside"]) / n,
        "tipped": bool(s["tipped"]),
        "first_tip_sample": int(s["first_tip_sample"]),
        "min_swing_clearance": float(s["min_swing_clearance"]),
        "fell": bool(s["fell"]),
        "fall_time": float(s["fall_time"]),
        "physical_fall": bool(s["physical_fall"]),
        "max_foot_pitch": float(s["max_foot_pitch"]),
        "completed": bool(s["completed"]),
        "steps_walked": int(s["steps_walked"]),
        "mzsm_per_step": [float(v) for v in s["mzsm_per_step"]],
        "impact_energy_loss": [float(v) for v in s["impact_energy_loss"]],
        "mse": float(s["mse"]),
        "mse_per_joint": [float(v) for v in s["mse_per_joint"]],
        "estimator_recoveries": int(record.meta.get("estimator_recoveries", 0) or 0),
    }
    walk = record.meta.get("walk")
    if isinstance(walk, dict):  # a preview-gait walk: its own metrics too
        out["walk"] = {k: walk.get(k) for k in WALK_METRIC_KEYS}
    return out
