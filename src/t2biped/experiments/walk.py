"""The walking experiment: how many steps does each configuration walk?

Every Table 3 configuration, for each noise reading and plant, walks
``steps`` steps of the paper's periodic gait (:func:`t2biped.gaits.paper_walk.plan_walk`)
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
preview-control gait instead: every controller x estimator x plant x
reading that :class:`~t2biped.loop.config.SimConfig` offers on it, the others
listed with the reason (:mod:`.walk_preview_grid`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..choices import NOISE_READINGS, PLANTS
from ..loop.registry import GAIT_KINDS, gait_kind, plant_kind, resolve
from .configs import PAPER_NOISE, ConfigSpec, table3_configs
from .output import ensure_dir, fmt_ci, markdown_table
from .plots import survival_figure
from .runner import Backend, GridResult, RunSpec
from .stats import mean_ci, rate_ci
from .table3 import partial_header, run_line
from .walk_output import WalkResult, ended_by, endings_line, noise_line, run_and_write, walk_cells
from .walk_preview_grid import PREVIEW_CONTROLLERS, PREVIEW_ESTIMATORS

__all__ = ["walk_specs", "walk_rows", "run_walk", "WalkResult", "WALK_COLUMNS", "survival_figure", "endings_line",
           "noise_line", "GAITS"]

#: The gaits ``t2biped walk`` walks.
GAITS = tuple(GAIT_KINDS)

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
    rows = []
    for plant, reading, c, results in walk_cells(grid, configs, readings, plants):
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
                     ended_by(r),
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


def run_walk(n_seeds: int = 100, *, steps: int = 10, first_seed: int = 0, noise: float = PAPER_NOISE,
             presets: Sequence[str] = ("paper", "calibrated"), readings: Sequence[str] = ("model", "state"),
             plants: Sequence[str] = ("rigid", "mujoco"), configs: Sequence[ConfigSpec] | None = None,
             backend: Backend | None = None, out_dir: str | Path | None = None,
             save_runs: str | Path | None = None, progress: bool | None = None,
             sim_extra: dict[str, Any] | None = None, store: Any = True, resume: bool = False,
             fresh: bool = False, partial: bool = False, gait: str = "paper",
             controllers: Sequence[str] = PREVIEW_CONTROLLERS,
             estimators: Sequence[str] = PREVIEW_ESTIMATORS) -> WalkResult:
    """Run the walk grid; with ``out_dir`` write walk.csv, walk.md, survival.png.

    ``gait``: "paper" (every Table 3 configuration on the paper's step;
    ``controllers`` and ``estimators`` are not used) or "preview" (the
    preview-control gait: ``controllers`` x ``estimators`` x ``plants`` x
    ``readings``, fuzzy controllers once per preset of ``presets``;
    ``configs`` is not used; :func:`.walk_preview_grid.run_preview_walk`).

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
    own_grid = gait_kind(gait).grid
    if own_grid is not None:
        return resolve(own_grid)(n_seeds, steps=steps, first_seed=first_seed, noise=noise, controllers=controllers,
                                 estimators=estimators, presets=presets, readings=readings, plants=plants,
                                 sim_extra=sim_extra, backend=backend, out_dir=out_dir, save_runs=save_runs,
                                 progress=progress, store=store, resume=resume, fresh=fresh, partial=partial)
    configs = list(configs) if configs is not None else table3_configs(presets)
    if out_dir is not None:
        ensure_dir(out_dir)
    seeds = range(first_seed, first_seed + n_seeds)
    specs = walk_specs(configs, seeds, steps=steps, noise=noise, readings=readings, plants=plants,
                       save_dir=save_runs, sim_extra=sim_extra)
    return run_and_write(specs, lambda grid: walk_rows(grid, configs, steps=steps, noise=noise, readings=readings,
                                                        plants=plants),
                          walk_markdown, WALK_COLUMNS, backend=backend, out_dir=out_dir, progress=progress,
                          store=store, resume=resume, fresh=fresh, partial=partial)
