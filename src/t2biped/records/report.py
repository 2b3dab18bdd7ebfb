"""What ``t2biped run`` prints: a run's numbers, what they mean, the verdict, what to try next.

The text is written for someone who has not read the paper: it says what
the ZMP and its margin are, why a positive mean margin can sit beside a
fall, what a tip means on the plant that was run, and which command to try
next. Every number comes from the record (:func:`t2biped.records.metrics.summarize`),
so what is printed is what a saved run file says. Terms are defined once in
``docs/glossary.md``.
"""

from __future__ import annotations

import importlib.util
import textwrap
from typing import Any

import numpy as np

from ..choices import NOISE_READING_TEXT
from ..loop.registry import controller_kind, estimator_kind, plant_kind
from .run_files import RunRecord

# Imports inside functions are lazy on purpose: the walk's formatter (t2biped.walk.loop) loads only for a walk's
# report.

__all__ = ["run_report", "walk_report", "GLOSSARY", "WIDTH"]

#: Line width of the report (characters).
WIDTH = 100


def _wrap(text: str, indent: str = "  ") -> list[str]:
    return textwrap.wrap(text, WIDTH, subsequent_indent=indent, break_on_hyphens=False)

#: Where the terms of the report are defined (relative to the checkout).
GLOSSARY = "docs/glossary.md"

def _noise_text(config: Any) -> str:
    variance = config.measurement_noise
    if variance == 0 and config.process_noise == 0:
        return "noise: none (a deterministic run)"
    paper = " (the paper's)" if variance == 1e-3 else ""
    text = f"noise: w, v ~ N(0, {variance:g} I){paper}; process noise on '{config.process_noise_on}': " \
           f"{NOISE_READING_TEXT[config.process_noise_on]}"
    if config.filter_process_noise is not None:
        text += f"; the filters' Q = {config.filter_process_noise:g} I"
    return text


def _verdict(s: dict[str, Any], record: RunRecord, rigid: bool) -> list[str]:
    t = record["t"]
    n = record.n_samples
    if rigid and s["tipped"]:
        k = s["first_tip_sample"]
        text = (f"verdict: FELL. The true ZMP left the sole at sample {k} (t = {t[k]:.3f} s). The welded plant "
                "holds the foot flat whatever the ZMP does; a real foot would turn about its edge there (a tip), "
                "so a tip counts as a fall.")
        if s["mzsm"] > 0:
            text += (f" The mean margin is positive because {n - s['samples_outside']} of the {n} samples keep "
                     "the ZMP on the sole; one sample off it is enough to fall.")
        return _wrap(text)
    if s["physical_fall"]:
        cause = record.meta.get("fall_cause") or (
            "the plant's fall criterion" if not rigid else "the ground would have to pull on the foot (vertical "
                                                            "reaction <= 0)")
        return _wrap(f"verdict: FELL at t = {s['fall_time']:.3f} s: {cause}. The record ends there.")
    if s["tipped"]:  # a contact plant: the foot started to turn, the run ended before it fell
        k = s["first_tip_sample"]
        return _wrap(f"verdict: TIPPING. The stance foot lost its heel or toe contact at sample {k} "
                     f"(t = {t[k]:.3f} s) and began to turn about its edge; the record ends before the plant's "
                     "fall criterion.")
    walked = f"{s['steps_walked']} steps" if record.meta.get("steps", 1) > 1 else "the step"
    return _wrap(f"verdict: WALKED {walked.upper()} with the stance foot flat: the true ZMP stayed on the "
                 f"support at every sample (minimum margin {s['min_margin']:+.4f} m).")


def _next(config: Any, s: dict[str, Any], out: str, rigid: bool) -> list[str]:
    tips = []
    noisy = config.measurement_noise > 0
    filtered = estimator_kind(config.estimator).filters
    if rigid and s["tipped"] and noisy and config.process_noise_on == "model" and filtered \
            and config.filter_process_noise is None:
        tips.append("the filter's Q = 1e-3 (the paper's) makes it follow the noisy measurement: "
                    "--filter-q 1e-9 matches it to this deterministic plant and keeps the foot flat")
    elif s["tipped"] and noisy and not filtered:
        tips.append("the raw measurement drives the loop: --estimator srukf --filter-q 1e-9 filters it")
    elif s["fell"] and not rigid and noisy:
        tips.append("--noise none for the noise-free run on this plant, or --plant rigid for the paper's welded foot")
    elif not s["fell"]:
        tips.append("t2biped table3 repeats this over 100 seeds and every configuration (about 30 s)")
    tips.append(_replay_tip(out, "run"))
    return _tip_lines(tips)


def _replay_tip(out: str, what: str) -> str:
    viz = "" if importlib.util.find_spec("meshcat") else " (after pip install -e '.[viz]')"
    return f"t2biped replay {out} shows the {what} in the browser{viz}"


def _tip_lines(tips: list[str]) -> list[str]:
    """The "next:" block: the first tip after the label, the others aligned under it."""
    lines = _wrap("next: " + tips[0], "      ")
    for tip in tips[1:]:
        lines += _wrap("      " + tip, "      ")
    return lines


def run_report(record: RunRecord, config: Any, summary: dict[str, Any], seed: int, out: str) -> list[str]:
    """The lines ``t2biped run`` prints for one saved run (without the final "saved" line).

    Parameters
    ----------
    record : the run record, as saved.
    config : the :class:`t2biped.loop.config.SimConfig` it was run with.
    summary : :func:`t2biped.records.metrics.summarize` of the record.
    seed : the run's seed.
    out : the record's path as the user gave it (for the replay command).
    """
    s, rigid = summary, plant_kind(config.plant).tip_is_fall
    steps = record.meta.get("steps", 1)
    what = "one step" if steps == 1 else f"a walk of {steps} steps"
    preset = (f" ({config.controller.upper()}, preset {config.preset})"
              if controller_kind(config.controller).fuzzy else "")
    plant = plant_kind(config.plant).text
    n = record.n_samples
    k_min = int(np.argmin(record["margin"]))
    support = "the sole" if rigid else "the loaded soles"
    lines = [
        *_wrap(f"{what} of the paper's Figure 2 loop: {controller_kind(config.controller).text}{preset} on "
               f"{estimator_kind(config.estimator).text}, seed {seed}"),
        f"plant: {plant}",
        *_wrap(_noise_text(config)),
        "",
        "The ZMP (zero-moment point) is where the ground's reaction acts on the feet; a foot stays flat only",
        "while it lies on the sole. The margin is its distance inside the nearer sole edge: positive on the",
        f"sole, negative off it. Terms: {GLOSSARY}.",
        f"  MZSM, the mean margin over the run (eq. 34)  {s['mzsm']:+.4f} m",
        f"  minimum margin                              {s['min_margin']:+.4f} m at sample {k_min} "
        f"(t = {record['t'][k_min]:.3f} s)",
        f"  samples with the ZMP off {support:16s}   {s['samples_outside']} of {n}",
    ]
    if steps > 1:
        lines.append(f"  steps walked                                {s['steps_walked']} of {steps}")
    if not rigid:
        lines.append(f"  largest stance-foot pitch                   {np.degrees(s['max_foot_pitch']):.2f} deg")
    floor = "through the floor; the welded model lets it" if rigid else "pressed into the soft floor"
    lines += [
        f"  swing sole clearance                        {1000 * s['min_swing_clearance']:+.2f} mm minimum "
        f"(negative: {floor})",
        f"  estimation MSE                              {s['mse']:.3e} rad^2 (joint angles, mean over samples)",
        "",
    ]
    lines += _verdict(s, record, rigid)
    lines += _next(config, s, out, rigid)
    return lines


def _walk_noise_text(config: Any, walk: dict[str, Any]) -> str:
    if "nees_mean" not in walk:
        return "noise: none; the controller reads the true state (a deterministic run)"
    sensing = walk.get("sensing") or {}
    variance = walk["measurement_noise"]
    paper = " (the paper's v)" if variance == 1e-3 else ""
    text = (f"sensors: joint encoders with v ~ N(0, {variance:g} I){paper} on the six joint angles and rates; "
            f"a trunk IMU, pitch noise std {sensing.get('imu_pitch_std', float('nan')):g} rad and gyro "
            f"{sensing.get('imu_gyro_std', float('nan')):g} rad/s; process noise on '{config.process_noise_on}': "
            f"{NOISE_READING_TEXT[config.process_noise_on]}")
    if sensing.get("filter_accel_std") is not None and estimator_kind(config.estimator).filters:
        text += f"; the filter's unmodelled acceleration sigma_a = {sensing['filter_accel_std']:g} rad/s^2"
    return text


def _walk_verdict(w: dict[str, Any]) -> list[str]:
    if w["fell"]:
        return _wrap(f"verdict: FELL at t = {w['fall_time']:.3f} s after {w['steps_walked']} of "
                     f"{w['steps_planned']} steps: {w['fall_cause'] or 'the plant fall criterion'}. "
                     "The record ends there.")
    return _wrap(f"verdict: WALKED {w['steps_walked']} OF {w['steps_planned']} STEPS: the measured centre of "
                 f"pressure stayed inside the support at every sample (minimum margin {w['min_margin']:+.4f} m).")


def walk_report(record: RunRecord, config: Any, summary: dict[str, Any], seed: int, out: str) -> list[str]:
    """The lines ``t2biped run --gait preview`` prints for one saved walk (without the final "saved" line).

    Parameters as :func:`run_report`; the numbers are the walk summary the record keeps in
    ``meta['walk']`` (:func:`t2biped.walk.loop.walk_preview`) and ``summary`` (the estimation MSE).
    """
    w = {k: (float("nan") if v is None else v) for k, v in record.meta["walk"].items()}
    kind = controller_kind(config.controller)
    preset = f" ({config.controller.upper()}, preset {config.preset})" if kind.fuzzy else ""
    lines = [
        *_wrap(f"a walk of {w['steps_planned']} steps, ZMP preview control with double support: {kind.text}{preset} "
               f"on {estimator_kind(config.estimator).text}, seed {seed}"),
        f"plant: {plant_kind(config.plant).text}",
        *_wrap(_walk_noise_text(config, w)),
        "",
        "The ZMP (zero-moment point) is where the ground's reaction acts; here it is the measured centre of",
        "pressure (CoP). The margin is its distance inside the support: the stance sole in single support, the",
        f"hull of both soles in double support; negative means a foot turns about its edge. Terms: {GLOSSARY}.",
        f"  steps walked                                {w['steps_walked']} of {w['steps_planned']}",
        f"  distance, speed                             {w['distance']:.3f} m, {w['speed']:.4f} m/s",
        f"  MZSM, the mean margin over the walk         {w['mzsm']:+.4f} m",
        f"  minimum margin (single support)             {w['min_margin_single']:+.4f} m",
        f"  minimum margin (all samples)                {w['min_margin']:+.4f} m",
        f"  largest pitch of a foot planned flat        {w['max_flat_foot_pitch_deg']:.2f} deg",
        "  falls                                       " + (f"1, at t = {w['fall_time']:.3f} s ({w['fall_cause']})"
                                                            if w["fell"] else "none"),
    ]
    if "nees_mean" in w:
        lo, hi = w["nees_band"]
        lines += [
            f"  estimation MSE                              {summary['mse']:.3e} rad^2 (joint angles, mean over "
            "samples)",
            f"  rms error, angles / rates                   {w['rms_error_angles']:.2e} rad / "
            f"{w['rms_error_rates']:.2e} rad/s (joints and trunk pitch)",
            f"  {'NEES (consistency, dimension ' + str(w['nees_dim']) + ')':44s}mean {w['nees_mean']:.2f}, "
            f"{100 * w['nees_in_band']:.1f} % of samples in its 95 % band [{lo:.2f}, {hi:.2f}]",
        ]
    if isinstance(w.get("filter_q_auto"), dict):
        from ..walk.loop import format_choice

        lines += _wrap("  " + format_choice(w["filter_q_auto"]).splitlines()[0], "    ")
    lines.append("")
    lines += _walk_verdict(w)
    return lines + _tip_lines([f"t2biped walk --gait preview --steps {w['steps_planned']} repeats this over 100 "
                               "seeds for every configuration", _replay_tip(out, "walk"),
                               "t2biped run --gait paper: the paper's one-step reproduction (welded foot, Table 3)"])
