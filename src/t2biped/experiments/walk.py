"""The walking experiment: how many steps does each configuration walk?

Every Table 3 configuration, for each noise reading and plant, walks
``steps`` steps of the paper's periodic gait (:func:`t2biped.walk_plan.plan_walk`)
from ``n_seeds`` seeds, with a tip ending the walk on the rigid plant
(``SimConfig.stop_at_tip``: the true ZMP off the sole is a tipping foot)
and the contact plant's own fall criterion on MuJoCo. Per cell:

* steps walked before the fall, mean and 95% t-interval (a walk that does
  not fall counts all ``steps``);
* the survival curve: the fraction of runs still walking at the start of
  step s (s = 0 .. steps), with Wilson 95% intervals;
* the MZSM of each step, over the runs that reached it.

Outputs: ``walk.csv`` (one row per cell), ``walk.md`` and ``survival.png``
(survival against step number, one panel per reading and plant).

``gait="preview"`` (``t2biped walk --gait preview``) walks the ZMP
preview-control gait instead (:mod:`t2biped.preview_walk`, issue 21):
noise-free whole-body computed torque on the true state for now, on each
plant, one row per plant with the walk metrics (steps walked, distance,
speed, the minimum single-support CoP margin, MZSM, the largest pitch of a
foot planned flat, scuffs) beside the survival curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..choices import NOISE_READINGS, PLANTS
from ..loop.registry import plant_kind
from .aggregate import group_results
from .configs import PAPER_NOISE, ConfigSpec, table3_configs
from .output import ensure_dir, fmt_ci, markdown_table, save_figure, write_csv, atomic_write_text
from .runner import Backend, GridResult, RunSpec, run_grid
from .stats import mean_ci, rate_ci
from .store import prepare_store
from .table3 import partial_header, run_line

__all__ = ["walk_specs", "walk_rows", "run_walk", "WalkResult", "WALK_COLUMNS", "survival_figure", "endings_line",
           "noise_line", "preview_walk_specs", "preview_walk_rows", "PREVIEW_WALK_COLUMNS", "GAITS"]

#: The gaits ``t2biped walk`` walks.
GAITS = ("paper", "preview")
#: The one configuration the preview walk runs with for now (the T2FLC and the estimators are the next issue's).
PREVIEW_CONFIGURATION = "ctc (preview gait)"

PREVIEW_WALK_COLUMNS = ["configuration", "gait", "reading", "plant", "noise", "steps", "seeds", "n_runs", "n_ok",
                        "n_failed", "steps_walked_mean", "steps_walked_ci_low", "steps_walked_ci_high",
                        "completed_rate", "completed_ci_low", "completed_ci_high", "survival",
                        "distance_mean_m", "speed_mean_m_s", "min_margin_single_m", "mzsm_mean_m",
                        "min_foot_margin_double_m", "max_flat_foot_pitch_deg", "scuffs", "early_contacts",
                        "fall_causes", "deduplicated", "ended_tip", "ended_fall", "walked_all"]

WALK_COLUMNS = ["configuration", "display", "reading", "plant", "noise", "steps", "seeds", "n_runs", "n_ok",
                "n_failed", "steps_walked_mean", "steps_walked_ci_low", "steps_walked_ci_high",
                "completed_rate", "completed_ci_low", "completed_ci_high", "survival", "mzsm_per_step",
                "impact_energy_loss_mean_j", "deduplicated", "ended_tip", "ended_fall", "walked_all"]


def walk_specs(configs: Sequence[ConfigSpec], seeds: Sequence[int], *, steps: int, noise: float,
               readings: Sequence[str], plants: Sequence[str], save_dir: str | Path | None = None,
               sim_extra: dict[str, Any] | None = None) -> list[RunSpec]:
    """Specs of the walk grid: plant x reading x configuration x seed."""
    options = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    extra = dict(sim_extra or {})
    return [RunSpec(config=c.sim_kwargs(noise, noise, process_noise_on=reading, plant=plant, stop_at_tip=True,
                                        gait={"steps": int(steps)}, **extra),
                    seed=int(s), group=c.label, options=options)
            for plant in plants for reading in readings for c in configs for s in seeds]


def walk_rows(grid: GridResult, configs: Sequence[ConfigSpec], *, steps: int, noise: float,
              readings: Sequence[str], plants: Sequence[str]) -> list[dict[str, Any]]:
    groups = group_results(grid.results, lambda r: (r.spec.config["plant"], r.spec.config["process_noise_on"],
                                                    r.group))
    rows = []
    for plant in plants:
        for reading in readings:
            for c in configs:
                results = groups.get((plant, reading, c.label), [])
                ok = [r for r in results if r.ok]
                walked = [int(r.summary["steps_walked"]) for r in ok]
                ci = mean_ci(walked)
                done = rate_ci(sum(w >= steps for w in walked), len(ok))
                survival = [sum(w >= s for w in walked) / len(ok) if ok else math.nan for s in range(steps + 1)]
                per_step = []
                for s in range(steps):
                    vals = [r.summary["mzsm_per_step"][s] for r in ok if len(r.summary["mzsm_per_step"]) > s]
                    per_step.append(float(np.mean(vals)) if vals else math.nan)
                losses = [e for r in ok for e in r.summary["impact_energy_loss"]]
                short = [r for r, w in zip(ok, walked) if w < steps]
                # Why each walk ended: a tip (rigid plant: the true ZMP off the sole) or a fall
                # (the vertical reaction gone, or the contact plant's fall criterion).
                tips = sum(1 for r in short if r.summary["tipped"] and plant_kind(plant).tip_is_fall)
                rows.append({
                    "configuration": c.label, "display": c.display, "reading": reading, "plant": plant,
                    "noise": float(noise), "steps": int(steps),
                    "seeds": f"{min(r.seed for r in results)}-{max(r.seed for r in results)}" if results else "",
                    "n_runs": len(results), "n_ok": len(ok), "n_failed": len(results) - len(ok),
                    "steps_walked_mean": ci.mean, "steps_walked_ci_low": ci.low, "steps_walked_ci_high": ci.high,
                    "completed_rate": done.rate, "completed_ci_low": done.low, "completed_ci_high": done.high,
                    "survival": survival, "mzsm_per_step": per_step,
                    "impact_energy_loss_mean_j": float(np.mean(losses)) if losses else math.nan,
                    "deduplicated": any(r.deduplicated for r in results),
                    "ended_tip": tips, "ended_fall": len(short) - tips, "walked_all": len(ok) - len(short)})
    return rows


#: Vertical spacing of coinciding survival curves (fraction of runs).
SURVIVAL_OFFSET = 0.008
_LINE_STYLES = ("-", "--", "-.", ":")


def survival_figure(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Fraction of runs still walking at the start of each step, a panel per (plant, reading)."""
    from matplotlib.ticker import MaxNLocator

    from .plots import _figure

    panels = sorted({(r["plant"], r["reading"]) for r in rows})
    cols = math.ceil(math.sqrt(len(panels))) if panels else 1
    nrows = math.ceil(len(panels) / cols)
    fig = _figure(4.2 * cols, 3.2 * nrows)
    axes = np.atleast_1d(fig.subplots(nrows, cols, sharey=True, squeeze=False)).ravel()
    for ax, (plant, reading) in zip(axes, panels):
        mine = [r for r in rows if (r["plant"], r["reading"]) == (plant, reading)]
        # Curves that coincide (often: every run ends in the same step) are drawn with their own
        # line style and a small vertical offset each, so that none hides another.
        coincide = len({tuple(np.round(r["survival"], 12)) for r in mine}) < len(mine)
        for j, r in enumerate(mine):
            s = np.arange(len(r["survival"]))
            offset = SURVIVAL_OFFSET * (j - (len(mine) - 1) / 2) if coincide else 0.0
            ax.step(s, np.asarray(r["survival"]) + offset, where="post", label=r["configuration"], lw=1.4,
                    color=f"C{j % 10}", linestyle=_LINE_STYLES[(j // 10 + j) % len(_LINE_STYLES)])
        if coincide:
            ax.text(0.98, 0.5, f"coinciding curves offset by {SURVIVAL_OFFSET:g} each", transform=ax.transAxes,
                    fontsize=6, color="0.35", ha="right")
        preview = any(r.get("gait") == "preview" for r in mine)
        ax.set_title(f"{plant} plant, preview gait" if preview else f"{plant} plant, w on {reading}", fontsize=9)
        ax.set_xlabel("steps completed (step 0 is the first)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(-0.08, 1.08)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("fraction of runs with >= that many steps")
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    axes[0].legend(fontsize=6, loc="upper right")
    fig.suptitle(f"Survival over {rows[0]['steps'] if rows else 0} steps (noise {rows[0]['noise'] if rows else 0:g})",
                 fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _ended_by(row: dict[str, Any]) -> str:
    parts = [f"{row['ended_tip']} tip", f"{row['ended_fall']} fall", f"{row['walked_all']} walked all"]
    return ", ".join(p for p in parts if not p.startswith("0 ")) or "-"


def noise_line(rows: Sequence[dict[str, Any]]) -> str:
    """One sentence on the noise the walks ran under, which is why most of them end early."""
    if not rows:
        return ""
    noise = rows[0]["noise"]
    readings = sorted({r["reading"] for r in rows})
    if noise == 0:
        return "Noise: none (deterministic walks: every seed walks the same)."
    paper = " (the paper's)" if noise == PAPER_NOISE else ""
    return (f"Noise: w, v ~ N(0, {noise:g} I){paper} on every run, under the reading(s) {', '.join(readings)} "
            "(docs/glossary.md); with it on, the walks end where 'ended by' says. `--noise none` walks "
            "without noise.")


def endings_line(rows: Sequence[dict[str, Any]]) -> str:
    """What ``t2biped walk`` prints after the grid: why its runs ended, in one line."""
    tips, falls, done = (sum(r[k] for r in rows) for k in ("ended_tip", "ended_fall", "walked_all"))
    median = np.median([r["steps_walked_mean"] for r in rows if r["n_ok"]]) if rows else math.nan
    return (f"walk: {tips} runs ended by a tip, {falls} by a fall, {done} walked every step "
            f"(median over cells of the mean steps walked: {median:.2f}). {noise_line(rows)}")


def walk_markdown(rows: Sequence[dict[str, Any]], grid: GridResult) -> str:
    headers = ["configuration", "plant", "reading", "steps walked [95% CI]", "walked all [95% CI]",
               "MZSM of step 0, 1, ...", "ended by", "ok/failed"]
    body = []
    for r in rows:
        per = ", ".join("-" if math.isnan(v) else f"{v:.4f}" for v in r["mzsm_per_step"][:5])
        if not plant_kind(r["plant"]).tip_is_fall:  # a contact plant: read its falls
            per = "n/a"
        body.append([r["display"] + (f" ({r['configuration'].split('@')[1]})" if "@" in r["configuration"] else ""),
                     r["plant"], r["reading"],
                     fmt_ci(r["steps_walked_mean"], r["steps_walked_ci_low"], r["steps_walked_ci_high"], ".2f"),
                     f"{r['completed_rate']:.2f} [{r['completed_ci_low']:.2f}, {r['completed_ci_high']:.2f}]"
                     if r["n_ok"] else "-",
                     per + (" ..." if len(r["mzsm_per_step"]) > 5 and per != "n/a" else ""),
                     _ended_by(r),
                     f"{r['n_ok']}/{r['n_failed']}" + (" (det.)" if r["deduplicated"] else "")])
    steps = rows[0]["steps"] if rows else 0
    lines = [*partial_header(grid), f"# Walking: steps walked before a fall, {steps} steps planned", "",
             noise_line(rows), "",
             markdown_table(headers, body, ["l", "l", "l", "r", "r", "l", "l", "r"]), "",
             "- A walk ends at its first tip on the rigid plant (true ZMP off the sole) and at the "
             "contact plant's fall criterion on MuJoCo (foot tilt > 10 deg or hip below half the leg).",
             "- steps walked: whole steps completed before the fall; mean over runs, 95% t-interval. "
             "walked all: fraction of runs completing every step, Wilson 95% interval.",
             "- MZSM of step s (step 0 is the first): over the runs that reached it, up to their fall (rigid "
             "plant only; on MuJoCo read the falls).",
             "- ended by: how the runs ended: a tip (rigid plant: the true ZMP left the sole), a fall (the "
             "ground would have to pull, or MuJoCo's fall criterion), or walking every step.",
             "- survival.png draws the survival curves.", run_line(grid)]
    return "\n".join(lines) + "\n"


@dataclass
class WalkResult:
    rows: list[dict[str, Any]]
    grid: GridResult
    markdown: str
    files: list[Path] = field(default_factory=list)


def run_walk(n_seeds: int = 100, *, steps: int = 10, first_seed: int = 0, noise: float = PAPER_NOISE,
             presets: Sequence[str] = ("paper", "calibrated"), readings: Sequence[str] = ("model", "state"),
             plants: Sequence[str] = ("rigid", "mujoco"), configs: Sequence[ConfigSpec] | None = None,
             backend: Backend | None = None, out_dir: str | Path | None = None,
             save_runs: str | Path | None = None, progress: bool | None = None,
             sim_extra: dict[str, Any] | None = None, store: Any = True, resume: bool = False,
             fresh: bool = False, partial: bool = False, gait: str = "paper") -> WalkResult:
    """Run the walk grid; with ``out_dir`` write walk.csv, walk.md, survival.png.

    ``gait``: "paper" (every Table 3 configuration on the paper's step) or
    "preview" (the preview-control gait, noise-free computed torque, one row
    per plant with the walk metrics; ``noise`` must be 0, ``presets``,
    ``readings`` and ``configs`` are not used).

    ``store``, ``resume``, ``fresh``, ``partial``: as for
    :func:`~t2biped.experiments.table3.run_table3` (the results store in
    ``out_dir/results.sqlite``; an interrupted walk grid resumes)."""
    for name, value, low in (("--seeds", n_seeds, 1), ("--steps", steps, 1), ("--first-seed", first_seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    for name, values, allowed in (("--readings", readings, NOISE_READINGS), ("--plants", plants, PLANTS)):
        values = list(values)
        bad = [v for v in values if v not in allowed]
        if not values or bad or len(set(values)) != len(values):
            raise ValueError(f"{name}: give distinct values of {', '.join(allowed)}, got {', '.join(values)}")
    if gait not in GAITS:
        raise ValueError(f"--gait must be one of {', '.join(GAITS)}, got {gait!r}")
    if gait == "preview":
        if noise or sim_extra:
            raise ValueError("the preview gait walks noise-free on the nominal plant for now (--noise none, no "
                             "--filter-q or --model-error): the T2FLC and the estimators on the walk are the "
                             "next issue's")
        return run_preview_walk(n_seeds, steps=steps, first_seed=first_seed, plants=plants, backend=backend,
                                out_dir=out_dir, save_runs=save_runs, progress=progress, store=store,
                                resume=resume, fresh=fresh, partial=partial)
    configs = list(configs) if configs is not None else table3_configs(presets)
    if out_dir is not None:
        ensure_dir(out_dir)
    seeds = range(first_seed, first_seed + n_seeds)
    specs = walk_specs(configs, seeds, steps=steps, noise=noise, readings=readings, plants=plants,
                       save_dir=save_runs, sim_extra=sim_extra)
    return _run_and_write(specs, lambda grid: walk_rows(grid, configs, steps=steps, noise=noise, readings=readings,
                                                        plants=plants),
                          walk_markdown, WALK_COLUMNS, backend=backend, out_dir=out_dir, progress=progress,
                          store=store, resume=resume, fresh=fresh, partial=partial)


def _run_and_write(specs: Sequence[RunSpec], rows_of: Any, markdown: Any, columns: Sequence[str], *,
                   backend: Backend | None, out_dir: str | Path | None, progress: bool | None, store: Any,
                   resume: bool, fresh: bool, partial: bool) -> WalkResult:
    """Run a walk grid through the results store; with ``out_dir`` write walk.csv, walk.md, survival.png."""
    db = prepare_store(store, out_dir, resume=resume, fresh=fresh)
    grid = run_grid(specs, backend, progress=progress, desc="walk", store=db, resume=resume, partial=partial)
    rows = rows_of(grid)
    result = WalkResult(rows, grid, markdown(rows, grid))
    if out_dir is not None:
        out = ensure_dir(out_dir)
        result.files = [write_csv(out / "walk.csv", rows, columns),
                        atomic_write_text(out / "walk.md", result.markdown),
                        survival_figure(rows, out / "survival.png")]
    return result


# --- the preview gait (issue 21) --------------------------------------------

def preview_walk_specs(seeds: Sequence[int], *, steps: int, plants: Sequence[str],
                       save_dir: str | Path | None = None) -> list[RunSpec]:
    """Specs of the preview walk grid: plant x seed, noise-free computed torque on the true state."""
    options = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    return [RunSpec(config={"controller": "ctc", "estimator": "none", "process_noise": 0.0,
                            "measurement_noise": 0.0, "plant": plant, "gait_name": "preview",
                            "gait": {"steps": int(steps)}},
                    seed=int(s), group=PREVIEW_CONFIGURATION, options=options)
            for plant in plants for s in seeds]


def _nan_stat(values: Sequence[Any], how) -> float:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(how(vals)) if vals else math.nan


def preview_walk_rows(grid: GridResult, *, steps: int, plants: Sequence[str]) -> list[dict[str, Any]]:
    """One row per plant: steps walked (mean, 95% CI), survival, and the walk metrics over the runs."""
    groups = group_results(grid.results, lambda r: r.spec.config["plant"])
    rows = []
    for plant in plants:
        results = groups.get(plant, [])
        ok = [r for r in results if r.ok]
        walks = [r.summary.get("walk") or {} for r in ok]
        walked = [int(r.summary["steps_walked"]) for r in ok]
        ci = mean_ci(walked)
        done = rate_ci(sum(w >= steps for w in walked), len(ok))
        falls = sum(w < steps for w in walked)
        causes = sorted({str(w.get("fall_cause")) for w in walks if w.get("fell")})
        rows.append({
            "configuration": PREVIEW_CONFIGURATION, "gait": "preview", "reading": "model", "plant": plant,
            "noise": 0.0, "steps": int(steps),
            "seeds": f"{min(r.seed for r in results)}-{max(r.seed for r in results)}" if results else "",
            "n_runs": len(results), "n_ok": len(ok), "n_failed": len(results) - len(ok),
            "steps_walked_mean": ci.mean, "steps_walked_ci_low": ci.low, "steps_walked_ci_high": ci.high,
            "completed_rate": done.rate, "completed_ci_low": done.low, "completed_ci_high": done.high,
            "survival": [sum(w >= s for w in walked) / len(ok) if ok else math.nan for s in range(steps + 1)],
            "distance_mean_m": _nan_stat([w.get("distance") for w in walks], np.mean),
            "speed_mean_m_s": _nan_stat([w.get("speed") for w in walks], np.mean),
            "min_margin_single_m": _nan_stat([w.get("min_margin_single") for w in walks], np.min),
            "mzsm_mean_m": _nan_stat([w.get("mzsm") for w in walks], np.mean),
            "min_foot_margin_double_m": _nan_stat([w.get("min_foot_margin_double") for w in walks], np.min),
            "max_flat_foot_pitch_deg": _nan_stat([w.get("max_flat_foot_pitch_deg") for w in walks], np.max),
            "scuffs": int(sum(int(w.get("scuffs") or 0) for w in walks)),
            "early_contacts": int(sum(int(w.get("early_contacts") or 0) for w in walks)),
            "fall_causes": "; ".join(causes),
            "deduplicated": any(r.deduplicated for r in results),
            "ended_tip": 0, "ended_fall": falls, "walked_all": len(ok) - falls})
    return rows


def preview_walk_markdown(rows: Sequence[dict[str, Any]], grid: GridResult) -> str:
    headers = ["plant", "steps walked [95% CI]", "walked all [95% CI]", "distance", "speed",
               "min single-support CoP margin", "MZSM", "min own-CoP margin, double support",
               "max pitch of a flat foot", "scuffs", "ended by", "ok/failed"]

    def num(v: float, fmt: str, unit: str) -> str:
        return "-" if not math.isfinite(v) else f"{v:{fmt}} {unit}"

    body = [[r["plant"], fmt_ci(r["steps_walked_mean"], r["steps_walked_ci_low"], r["steps_walked_ci_high"], ".2f"),
             f"{r['completed_rate']:.2f} [{r['completed_ci_low']:.2f}, {r['completed_ci_high']:.2f}]"
             if r["n_ok"] else "-",
             num(r["distance_mean_m"], ".3f", "m"), num(r["speed_mean_m_s"], ".4f", "m/s"),
             num(r["min_margin_single_m"], ".4f", "m"), num(r["mzsm_mean_m"], ".4f", "m"),
             num(r["min_foot_margin_double_m"], ".4f", "m"), num(r["max_flat_foot_pitch_deg"], ".3f", "deg"),
             str(r["scuffs"]), _ended_by(r) + (f" ({r['fall_causes']})" if r["fall_causes"] else ""),
             f"{r['n_ok']}/{r['n_failed']}" + (" (det.)" if r["deduplicated"] else "")] for r in rows]
    steps = rows[0]["steps"] if rows else 0
    lines = [*partial_header(grid), f"# Walking the preview gait: {steps} steps planned", "",
             "Gait: ZMP preview control with double support (t2biped.gaits.preview, defaults: 0.10 m steps, "
             "1 s single and 0.25 s double support); whole-body computed torque on the true state; "
             "noise-free (the T2FLC and the estimators on the walk are the next issue's).", "",
             markdown_table(headers, body, ["l", "r", "r", "r", "r", "r", "r", "r", "r", "r", "l", "r"]), "",
             "- A walk ends at a fall: a foot planned on the floor whose own CoP leaves its sole, a pull on the "
             "floor or a slip (rigid plant), the contact plant's fall criterion (MuJoCo).",
             "- distance: how far the front foot got; speed: distance over the walking time (a walk that falls "
             "has none).",
             "- min single-support CoP margin: the smallest distance of the CoP inside the stance sole over "
             "single support, over every run; MZSM: the mean margin in the support polygon over the walk, "
             "mean over runs; own-CoP margin: each foot's CoP in its own sole while both feet are down.",
             "- max pitch of a flat foot: the largest pitch of a foot the plan has flat on the floor (0 on the "
             "welded plant by construction); scuffs: samples with a swing sole planned >= 1 mm up "
             "touching the floor.",
             "- survival.png draws the survival curves.", run_line(grid)]
    return "\n".join(lines) + "\n"


def run_preview_walk(n_seeds: int, *, steps: int, first_seed: int, plants: Sequence[str], backend: Backend | None,
                     out_dir: str | Path | None, save_runs: str | Path | None, progress: bool | None,
                     store: Any, resume: bool, fresh: bool, partial: bool) -> WalkResult:
    """The preview-gait half of :func:`run_walk`."""
    if out_dir is not None:
        ensure_dir(out_dir)
    seeds = range(first_seed, first_seed + n_seeds)
    specs = preview_walk_specs(seeds, steps=steps, plants=plants, save_dir=save_runs)
    return _run_and_write(specs, lambda grid: preview_walk_rows(grid, steps=steps, plants=plants),
                          preview_walk_markdown, PREVIEW_WALK_COLUMNS, backend=backend, out_dir=out_dir,
                          progress=progress, store=store, resume=resume, fresh=fresh, partial=partial)
