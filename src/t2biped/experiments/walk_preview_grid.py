r"""The walk grid on the preview gait: every Table 3 configuration that walks, how far it walks.

``t2biped walk --gait preview`` runs controller x estimator x plant x
noise reading (x fuzzy preset for the T1FLC / T2FLC rows), ``n_seeds``
seeds each, every run one :func:`t2biped.walk.loop.preview_record` of
``SimConfig(gait_name="preview", ...)`` through the grid machinery
(:func:`.runner.run_grid`: backends, results store, resume; a run is a pure
function of its spec, so the numbers do not depend on ``--jobs``).

A configuration :class:`~t2biped.loop.config.SimConfig` refuses on the preview
gait (a controller, an estimator, a noise reading or a model error it does
not offer yet) is not run: its row carries ``skipped`` = "not offered on the
preview gait: <the ParameterError's text>", and ``walk.md`` lists it.

Per row (configuration, plant, reading), over the runs that completed
(``n_ok``; a run that raised is counted in ``n_failed`` and nowhere else):

* steps walked (:func:`~t2biped.walk.loop.walk_preview`'s
  ``steps_walked``): mean and 95 % t-interval;
* survival: S(s) = #{runs with steps walked >= s} / n_ok, s = 0 .. steps,
  each point with its Wilson 95 % interval (``survival_ci_low/high``);
  walked all = S(steps), Wilson 95 %;
* MZSM over the walk (each run's mean support-polygon margin, m): mean and
  95 % t-interval; min margin: the smallest margin of any sample of any run;
* falls: runs whose walk ended in a fall, and their causes grouped
  (:func:`fall_cause_kind`: the walk summary's ``fall_cause`` without its
  numbers);
* NEES (estimator rows only): the mean over runs of each run's mean NEES
  (dimension 14, :mod:`t2biped.walk.sensing`) and of each run's share of
  samples inside the chi-square 95 % band.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..choices import CONTROLLERS, ESTIMATORS, FLC_CONTROLLERS, PRESETS
from ..errors import ParameterError
from ..loop.config import SimConfig
from ..loop.registry import estimator_kind
from .configs import ConfigSpec
from .output import ensure_dir, fmt_ci, markdown_table
from .runner import Backend, GridResult, RunSpec
from .stats import mean_ci, rate_ci
from .table3 import partial_header, run_line
from .walk_output import WalkResult, noise_line, run_and_write, walk_cells

__all__ = ["PREVIEW_CONTROLLERS", "PREVIEW_ESTIMATORS", "PREVIEW_READINGS", "PREVIEW_WALK_COLUMNS", "SKIP_PREFIX",
           "preview_configs", "resolve_presets", "preview_walk_specs", "preview_walk_rows", "run_preview_walk",
           "fall_cause_kind", "refusal", "skipped_by_reason"]

#: Defaults of the grid: Table 3's controllers, without and with the paper's estimator, both readings
#: that put the noise somewhere real (the filters' model and the joint torques).
PREVIEW_CONTROLLERS = ("pid", "ctc", "t1flc", "t2flc")
PREVIEW_ESTIMATORS = ("none", "srukf")
PREVIEW_READINGS = ("model", "torque")
#: The fuzzy rows' preset by default, and the one taken while 'walk' is not a preset yet.
DEFAULT_PRESET, FALLBACK_PRESET = "walk", "calibrated"
SKIP_PREFIX = "not offered on the preview gait: "

PREVIEW_WALK_COLUMNS = [
    "configuration", "display", "gait", "controller", "estimator", "preset", "reading", "plant", "noise", "steps",
    "seeds", "n_runs", "n_ok", "n_failed", "steps_walked_mean", "steps_walked_ci_low", "steps_walked_ci_high",
    "completed_rate", "completed_ci_low", "completed_ci_high", "survival", "survival_ci_low", "survival_ci_high",
    "mzsm_mean_m", "mzsm_ci_low_m", "mzsm_ci_high_m", "min_margin_m", "min_margin_single_m",
    "min_foot_margin_double_m", "distance_mean_m", "speed_mean_m_s", "max_flat_foot_pitch_deg", "scuffs",
    "early_contacts", "falls", "fall_causes", "nees_mean", "nees_in_band", "deduplicated", "ended_tip",
    "ended_fall", "walked_all", "skipped"]


def resolve_presets(presets: Sequence[str] | None) -> tuple[list[str], str]:
    """The fuzzy rows' presets and a note: 'walk' becomes 'calibrated' while it is not a preset yet."""

    wanted = list(presets) if presets else [DEFAULT_PRESET]
    if DEFAULT_PRESET in wanted and DEFAULT_PRESET not in PRESETS:
        out = list(dict.fromkeys(FALLBACK_PRESET if p == DEFAULT_PRESET else p for p in wanted))
        return out, (f"Preset '{DEFAULT_PRESET}' (the walking gait's calibrated preset) is not a preset of this "
                     f"version: the fuzzy controllers use '{FALLBACK_PRESET}' instead.")
    return wanted, ""


def preview_configs(controllers: Sequence[str], estimators: Sequence[str],
                    presets: Sequence[str]) -> list[ConfigSpec]:
    """controller x estimator, the fuzzy controllers once per preset (ValueError naming a bad name)."""

    for name, values, allowed in (("--controllers", controllers, CONTROLLERS),
                                  ("--estimators", estimators, ESTIMATORS)):
        values = list(values)
        bad = [v for v in values if v not in allowed]
        if not values or bad or len(set(values)) != len(values):
            raise ValueError(f"{name}: give distinct values of {', '.join(allowed)}, got {', '.join(values)}")
    return [ConfigSpec(c, e, p) for c in controllers for e in estimators
            for p in (presets if c in FLC_CONTROLLERS else ["paper"])]


def refusal(config: dict[str, Any]) -> str | None:
    """None if ``SimConfig`` takes ``config``; else why not, as a skipped row says it."""

    try:
        SimConfig.from_dict(dict(config))
    except ParameterError as exc:
        return SKIP_PREFIX + str(exc)
    return None


def preview_walk_specs(configs: Sequence[ConfigSpec], seeds: Sequence[int], *, steps: int, noise: float,
                       readings: Sequence[str], plants: Sequence[str], save_dir: str | Path | None = None,
                       sim_extra: dict[str, Any] | None = None
                       ) -> tuple[list[RunSpec], dict[tuple[str, str, str], str]]:
    """Specs of the grid (plant x reading x configuration x seed) and the skipped cells' reasons,
    keyed (plant, reading, label)."""
    options = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    specs: list[RunSpec] = []
    skipped: dict[tuple[str, str, str], str] = {}
    for plant in plants:
        for reading in readings:
            for c in configs:
                config = c.sim_kwargs(noise, noise, process_noise_on=reading, plant=plant, gait_name="preview",
                                      gait={"steps": int(steps)}, **dict(sim_extra or {}))
                why = refusal(config)
                if why is not None:
                    skipped[(plant, reading, c.label)] = why
                    continue
                specs += [RunSpec(config=config, seed=int(s), group=c.label, options=options) for s in seeds]
    return specs, skipped


_BRACKETS = re.compile(r"\[[^\]]*\]|\([^)]*\d[^)]*\)")
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(\s*(m|N|deg|rad)\b)?")


def fall_cause_kind(cause: Any) -> str:
    """A fall cause without its numbers, so that causes group: "stance foot's CoP -0.0448 m outside its
    sole [-0.0300, 0.0700]" -> "stance foot's CoP outside its sole"."""
    text = _NUMBER.sub("", _BRACKETS.sub("", str(cause or "")))
    return " ".join(text.split()).strip(" ,;:") or "unnamed"


def _finite(values: Sequence[Any]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def _stat(values: Sequence[Any], how) -> float:
    vals = _finite(values)
    return float(how(vals)) if vals else math.nan


def _cell_row(results: Sequence[Any], c: ConfigSpec, *, steps: int) -> dict[str, Any]:
    """The numbers of one cell's runs (module docstring)."""
    ok = [r for r in results if r.ok]
    walks = [r.summary.get("walk") or {} for r in ok]
    walked = [int(r.summary["steps_walked"]) for r in ok]
    survival = [rate_ci(sum(w >= s for w in walked), len(ok)) for s in range(steps + 1)]
    ci, mz = mean_ci(walked), mean_ci(_finite([w.get("mzsm") for w in walks]))
    fell = [w for w in walks if w.get("fell")]
    causes = Counter(fall_cause_kind(w.get("fall_cause")) for w in fell)
    short = sum(w < steps for w in walked)
    estimated = estimator_kind(c.estimator).filters
    return {
        "n_runs": len(results), "n_ok": len(ok), "n_failed": len(results) - len(ok),
        "seeds": f"{min(r.seed for r in results)}-{max(r.seed for r in results)}" if results else "",
        "steps_walked_mean": ci.mean, "steps_walked_ci_low": ci.low, "steps_walked_ci_high": ci.high,
        "completed_rate": survival[-1].rate, "completed_ci_low": survival[-1].low,
        "completed_ci_high": survival[-1].high, "survival": [s.rate for s in survival],
        "survival_ci_low": [s.low for s in survival], "survival_ci_high": [s.high for s in survival],
        "mzsm_mean_m": mz.mean, "mzsm_ci_low_m": mz.low, "mzsm_ci_high_m": mz.high,
        "min_margin_m": _stat([w.get("min_margin") for w in walks], np.min),
        "min_margin_single_m": _stat([w.get("min_margin_single") for w in walks], np.min),
        "min_foot_margin_double_m": _stat([w.get("min_foot_margin_double") for w in walks], np.min),
        "distance_mean_m": _stat([w.get("distance") for w in walks], np.mean),
        "speed_mean_m_s": _stat([w.get("speed") for w in walks], np.mean),
        "max_flat_foot_pitch_deg": _stat([w.get("max_flat_foot_pitch_deg") for w in walks], np.max),
        "scuffs": int(sum(int(w.get("scuffs") or 0) for w in walks)),
        "early_contacts": int(sum(int(w.get("early_contacts") or 0) for w in walks)),
        "falls": len(fell), "fall_causes": "; ".join(f"{k}: {n}" for k, n in sorted(causes.items())),
        "nees_mean": _stat([w.get("nees_mean") for w in walks], np.mean) if estimated else math.nan,
        "nees_in_band": _stat([w.get("nees_in_band") for w in walks], np.mean) if estimated else math.nan,
        "deduplicated": any(r.deduplicated for r in results),
        "ended_tip": 0, "ended_fall": short, "walked_all": len(ok) - short}


def preview_walk_rows(grid: GridResult, configs: Sequence[ConfigSpec], skipped: dict[tuple[str, str, str], str],
                      *, steps: int, noise: float, readings: Sequence[str],
                      plants: Sequence[str]) -> list[dict[str, Any]]:
    """One row per (plant, reading, configuration), skipped ones included with their reason."""
    rows = []
    for plant, reading, c, results in walk_cells(grid, configs, readings, plants):
        row = {"configuration": c.label, "display": c.display, "gait": "preview", "controller": c.controller,
               "estimator": c.estimator, "preset": c.preset if c.uses_flc else "", "reading": reading,
               "plant": plant, "noise": float(noise), "steps": int(steps),
               "skipped": skipped.get((plant, reading, c.label), "")}
        row.update(_cell_row(results, c, steps=steps))
        rows.append(row)
    return rows


def skipped_by_reason(rows: Sequence[dict[str, Any]]) -> dict[str, list[str]]:
    """The skipped cells ("label, plant, w on reading") under each distinct reason."""
    out: dict[str, list[str]] = {}
    for r in rows:
        if r.get("skipped"):
            out.setdefault(r["skipped"], []).append(f"{r['configuration']}, {r['plant']}, w on {r['reading']}")
    return out


def _num(v: float, fmt: str, unit: str = "") -> str:
    return "-" if not math.isfinite(v) else f"{v:{fmt}}{(' ' + unit) if unit else ''}"


def preview_walk_markdown(rows: Sequence[dict[str, Any]], grid: GridResult, note: str = "") -> str:
    headers = ["configuration", "plant", "reading", "steps walked [95% CI]", "walked all [Wilson 95%]",
               "MZSM (m) [95% CI]", "min margin (m)", "falls (causes)", "NEES mean, in band", "ok/failed"]
    ran = [r for r in rows if not r["skipped"]]
    body = [[r["configuration"], r["plant"], r["reading"],
             fmt_ci(r["steps_walked_mean"], r["steps_walked_ci_low"], r["steps_walked_ci_high"], ".2f"),
             f"{r['completed_rate']:.2f} [{r['completed_ci_low']:.2f}, {r['completed_ci_high']:.2f}]"
             if r["n_ok"] else "-",
             fmt_ci(r["mzsm_mean_m"], r["mzsm_ci_low_m"], r["mzsm_ci_high_m"]), _num(r["min_margin_m"], ".4f"),
             f"{r['falls']}" + (f" ({r['fall_causes']})" if r["fall_causes"] else ""),
             "-" if not math.isfinite(r["nees_mean"]) else f"{r['nees_mean']:.2f}, {100 * r['nees_in_band']:.0f} %",
             f"{r['n_ok']}/{r['n_failed']}" + (" (det.)" if r["deduplicated"] else "")] for r in ran]
    skipped = [f"- {why} ({', '.join(cells)})" for why, cells in skipped_by_reason(rows).items()]
    steps = rows[0]["steps"] if rows else 0
    lines = [*partial_header(grid), f"# Walking the preview gait: {steps} steps planned", "",
             "Gait: ZMP preview control with double support (t2biped.gaits.preview); each configuration's "
             "controller on the joints' measurement, the trunk IMU and its estimator (or the raw "
             "measurement), t2biped.walk.sensing. " + noise_line(rows), ""]
    if note:
        lines += [note, ""]
    lines += [markdown_table(headers, body, ["l", "l", "l", "r", "r", "r", "r", "l", "r", "r"]), ""]
    if skipped:
        lines += ["Not run (SimConfig refuses them on the preview gait), by reason:", "", *skipped, ""]
    lines += ["- A walk ends at a fall: a foot planned on the floor whose own CoP leaves its sole, a pull on the "
              "floor or a slip (rigid plant), the contact plant's fall criterion (MuJoCo).",
              "- steps walked: whole steps completed before the fall, mean over runs, 95% t-interval; walked all: "
              "the fraction of runs that walked every step, Wilson 95% interval (survival.png: the survival "
              "curve of every row with its Wilson band).",
              "- MZSM: each run's mean margin in the support polygon over its walk (true simulated state), mean "
              "over runs with its 95% t-interval; min margin: the smallest sample of any run.",
              "- falls: runs that fell, by cause (the walk summary's fall_cause without its numbers).",
              "- NEES (estimator rows): mean over runs of each run's mean NEES (dimension 14) and of its share of "
              "samples inside the chi-square 95% band.", run_line(grid)]
    return "\n".join(lines) + "\n"


def run_preview_walk(n_seeds: int, *, steps: int, first_seed: int, noise: float, controllers: Sequence[str],
                     estimators: Sequence[str], presets: Sequence[str] | None, readings: Sequence[str],
                     plants: Sequence[str], sim_extra: dict[str, Any] | None, backend: Backend | None,
                     out_dir: str | Path | None, save_runs: str | Path | None, progress: bool | None,
                     store: Any, resume: bool, fresh: bool, partial: bool) -> WalkResult:
    """The preview-gait grid of :func:`.walk.run_walk` (module docstring)."""
    presets, note = resolve_presets(presets)
    configs = preview_configs(controllers, estimators, presets)
    note = note if any(c.uses_flc for c in configs) else ""
    if out_dir is not None:
        ensure_dir(out_dir)
    seeds = range(first_seed, first_seed + n_seeds)
    specs, skipped = preview_walk_specs(configs, seeds, steps=steps, noise=noise, readings=readings,
                                        plants=plants, save_dir=save_runs, sim_extra=sim_extra)
    result = run_and_write(
        specs, lambda grid: preview_walk_rows(grid, configs, skipped, steps=steps, noise=noise, readings=readings,
                                              plants=plants),
        lambda rows, grid: preview_walk_markdown(rows, grid, note), PREVIEW_WALK_COLUMNS, backend=backend,
        out_dir=out_dir, progress=progress, store=store, resume=resume, fresh=fresh, partial=partial)
    result.note = note
    return result
