r"""Type-2 against type-1 at equal cost on the preview walk (``t2biped compare-types --gait preview``).

Per plant, noise reading and plant model error (a *cell*), a T1FLC and a
T2FLC are tuned with the same optimizer, budget, training seeds (0 ..
``train_seeds`` - 1), template (the ``walk`` preset, ``calibrated`` while
there is none) and objective
(:class:`~t2biped.tuning.walk_objective.WalkObjective`: steps walked first,
then falls, then the mean MZSM over the walk); then the two tuned
controllers and the template as T1 and as T2 walk the same **held-out**
seeds (1000 ..) through the grid machinery (:func:`.runner.run_grid`).
Per controller: steps walked (mean, 95 % t-interval), walked all and fell
(Wilson 95 %), MZSM over the walk (mean, 95 % t-interval); per cell the
difference tuned T2 - tuned T1 of the mean steps walked and of the mean MZSM,
each with its Welch 95 % interval (:func:`welch_ci`), and the verdict:

* "T2 better" / "T1 better": the steps-walked difference's interval
  excludes 0; else the MZSM difference's interval excludes 0 ("(MZSM)");
* "not resolved": both intervals hold 0.

A cell :class:`~t2biped.loop.config.SimConfig` refuses (a controller or a model
error the preview gait does not offer yet) is one row with the reason
("not offered on the preview gait: ...") and no numbers.

Outputs (``out_dir``): ``presets/{t1,t2}_{plant}_{reading}_e{error}.toml``
(with provenance and ``.ckpt.json`` checkpoints: an interrupted study
resumes), ``typecompare_walk.csv``, ``typecompare_walk.md``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..choices import PRESETS
from ..errors import ParameterError
from ..loop.config import SimConfig
from ..tuning.run import HOLDOUT_FIRST_SEED
from ..tuning.walk_objective import tune_walk, walk_stats
from .output import atomic_write_text, ensure_dir, fmt_ci, markdown_table, write_csv
from .runner import RunSpec, run_grid
from .typecompare import TypeComparison
from .walk_preview_grid import refusal, resolve_presets

__all__ = ["run_walk_type_comparison", "welch_ci", "verdict", "WALK_COLUMNS"]

WALK_COLUMNS = ["plant", "reading", "model_error", "controller", "type", "n", "n_failed", "steps_walked",
                "steps_ci_low", "steps_ci_high", "walked_all", "walked_all_ci_low", "walked_all_ci_high",
                "fall_rate", "fall_ci_low", "fall_ci_high", "mzsm", "mzsm_ci_low", "mzsm_ci_high", "verdict",
                "preset_file", "skipped"]
DIFFERENCE = "tuned T2 - tuned T1"


def welch_ci(a: Sequence[float], b: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """mean(a) - mean(b) and its Welch ``level`` interval: d +/- t_{nu} sqrt(s_a^2/n_a + s_b^2/n_b), nu the
    Welch-Satterthwaite degrees of freedom. Both samples constant: a zero-width interval; fewer than two
    values in either: NaN bounds."""

    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size == 0 or y.size == 0:
        return math.nan, math.nan, math.nan
    d = float(x.mean() - y.mean())
    if x.size < 2 or y.size < 2:
        return d, math.nan, math.nan
    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(va + vb)
    if se == 0.0:
        return d, d, d
    nu = (va + vb) ** 2 / (va ** 2 / (x.size - 1) + vb ** 2 / (y.size - 1))
    from scipy.stats import t  # lazy: scipy.stats costs 0.75 s at import

    half = float(t.ppf(0.5 + level / 2.0, nu)) * se
    return d, d - half, d + half


def verdict(steps_diff: tuple[float, float, float], mzsm_diff: tuple[float, float, float]) -> str:
    """The cell's answer from the (difference, low, high) of steps walked and of MZSM (module docstring)."""
    for (_, low, high), what in ((steps_diff, ""), (mzsm_diff, " (MZSM)")):
        if low > 0:
            return "T2 better" + what
        if high < 0:
            return "T1 better" + what
    return "not resolved"


def _held_out(configs: dict[str, dict[str, Any]], seeds: Sequence[int], half_sole: float, backend: Any,
              progress: bool | None) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, int]]:
    """Per controller name: (steps walked, fell, MZSM, failed runs) on the held-out seeds, through run_grid.
    A run that raised walked 0 steps, fell, and has MZSM -half_sole (as in the objective)."""

    specs = [RunSpec(config=config, seed=int(s), group=name) for name, config in configs.items() for s in seeds]
    grid = run_grid(specs, backend, progress=progress, desc="held out")
    out = {}
    for name in configs:
        mine = [r for r in grid.results if r.group == name]
        walks = [(r.summary.get("walk") or {}) if r.ok else {} for r in mine]
        steps = np.array([int(w.get("steps_walked", 0)) if r.ok else 0 for r, w in zip(mine, walks)])
        fell = np.array([bool(w.get("fell", True)) if r.ok else True for r, w in zip(mine, walks)])
        mzsm = np.array([float(w["mzsm"]) if r.ok and w.get("mzsm") is not None else -half_sole
                         for r, w in zip(mine, walks)])
        out[name] = (steps, fell, mzsm, sum(not r.ok for r in mine))
    return out


def _row(cell: dict[str, Any], name: str, kind: str, stats: dict[str, Any], n_failed: int,
         preset_file: str) -> dict[str, Any]:
    return {**cell, "controller": name, "type": kind, "n": stats["n"], "n_failed": n_failed,
            "steps_walked": stats["steps_walked"], "steps_ci_low": stats["steps_ci"][0],
            "steps_ci_high": stats["steps_ci"][1], "walked_all": stats["walked_all"],
            "walked_all_ci_low": stats["walked_all_ci"][0], "walked_all_ci_high": stats["walked_all_ci"][1],
            "fall_rate": stats["fall_rate"], "fall_ci_low": stats["fall_ci"][0], "fall_ci_high": stats["fall_ci"][1],
            "mzsm": stats["mzsm"], "mzsm_ci_low": stats["mzsm_ci"][0], "mzsm_ci_high": stats["mzsm_ci"][1],
            "verdict": "", "preset_file": preset_file, "skipped": ""}


def _difference_row(cell: dict[str, Any], t2: tuple, t1: tuple) -> dict[str, Any]:
    steps, mz = welch_ci(t2[0], t1[0]), welch_ci(t2[2], t1[2])
    nan = math.nan
    return {**cell, "controller": DIFFERENCE, "type": "t2-t1", "n": len(t2[0]), "n_failed": t2[3] + t1[3],
            "steps_walked": steps[0], "steps_ci_low": steps[1], "steps_ci_high": steps[2],
            "walked_all": nan, "walked_all_ci_low": nan, "walked_all_ci_high": nan, "fall_rate": nan,
            "fall_ci_low": nan, "fall_ci_high": nan, "mzsm": mz[0], "mzsm_ci_low": mz[1], "mzsm_ci_high": mz[2],
            "verdict": verdict(steps, mz), "preset_file": "", "skipped": ""}


def _cell(out: Path, cell: dict[str, Any], base: dict[str, Any], *, template: str, budget: int, popsize: int,
          train_seeds: int, hold: list[int], seed: int, backend: Any, progress: bool | None,
          log: Any) -> list[dict[str, Any]]:
    """Tune T1 and T2 in one cell, walk the held-out seeds, return its rows."""

    sim_config = SimConfig.from_dict({**base, "model_error": 0.0})
    files = {}
    for kind in ("t2", "t1"):
        path = ensure_dir(out / "presets") / f"{kind}_{cell['plant']}_{cell['reading']}_e{cell['model_error']:g}.toml"
        log(f"tuning {kind.upper()}FLC on the walk, {cell['plant']}, w on {cell['reading']}, model error "
            f"{cell['model_error']:g} -> {path}")
        tune_walk(path, kind=kind, sim_config=dataclasses.replace(sim_config, controller=f"{kind}flc"),
                  train_seeds=range(train_seeds), budget=budget, popsize=popsize, seed=seed, template=template,
                  model_error=cell["model_error"], backend=backend, progress=progress, holdout_seeds=hold)
        files[kind] = path
    controllers = {"tuned T2": ("t2", str(files["t2"].resolve())), "tuned T1": ("t1", str(files["t1"].resolve())),
                   f"{template} T2": ("t2", template), f"{template} T1": ("t1", template)}
    configs = {name: {**base, "controller": f"{kind}flc", "preset": preset}
               for name, (kind, preset) in controllers.items()}
    runs = _held_out(configs, hold, 0.5 * sim_config.biped.sole_length, backend, progress)
    steps = int(base["gait"]["steps"])
    rows = [_row(cell, name, kind, walk_stats(*runs[name][:3], steps), runs[name][3],
                 str(Path(preset).relative_to(out.resolve())) if preset.endswith(".toml") else preset)
            for name, (kind, preset) in controllers.items()]
    return rows + [_difference_row(cell, runs["tuned T2"], runs["tuned T1"])]


def run_walk_type_comparison(out_dir: str | Path, *, plants: Sequence[str] = ("rigid", "mujoco"),
                             readings: Sequence[str] = ("model", "torque"),
                             model_errors: Sequence[float] = (0.0, 0.1, 0.2), steps: int = 10, budget: int = 240,
                             popsize: int = 2, train_seeds: int = 4, holdout: int = 50, seed: int = 0,
                             estimator: str = "srukf", noise: float = 1e-3, template: str | None = None,
                             backend: Any = None, progress: bool | None = None, log: Any = print) -> Any:
    """Tune and compare on the walk (module docstring); returns the rows and writes the files."""

    (template,), note = resolve_presets([template] if template else None)
    if template not in PRESETS:
        raise ParameterError(f"--template must be one of {', '.join(PRESETS)} (or walk), got {template!r}")
    out = ensure_dir(out_dir)
    hold = list(range(HOLDOUT_FIRST_SEED, HOLDOUT_FIRST_SEED + holdout))
    rows: list[dict[str, Any]] = []
    for plant in plants:
        for reading in readings:
            for error in model_errors:
                cell = {"plant": plant, "reading": reading, "model_error": float(error)}
                base = {"controller": "t2flc", "estimator": estimator, "preset": template, "process_noise": noise,
                        "measurement_noise": noise, "process_noise_on": reading, "plant": plant,
                        "model_error": float(error), "gait_name": "preview", "gait": {"steps": int(steps)}}
                why = next(filter(None, (refusal({**base, "controller": f"{k}flc"}) for k in ("t2", "t1"))), None)
                if why is not None:
                    log(f"skipped {plant}, w on {reading}, model error {error:g}: {why}")
                    rows.append({**cell, **{c: "" for c in WALK_COLUMNS if c not in cell}, "skipped": why})
                    continue
                rows += _cell(out, cell, base, template=template, budget=budget, popsize=popsize,
                              train_seeds=train_seeds, hold=hold, seed=seed, backend=backend, progress=progress,
                              log=log)
    md = walk_markdown(rows, budget=budget, train_seeds=train_seeds, holdout=holdout, estimator=estimator,
                       noise=noise, steps=steps, template=template, note=note)
    result = TypeComparison(rows, md)
    result.files = [write_csv(out / "typecompare_walk.csv", rows, WALK_COLUMNS),
                    atomic_write_text(out / "typecompare_walk.md", md)]
    return result


def _interval(r: dict[str, Any], key: str, low: str, high: str, fmt: str) -> str:
    return fmt_ci(r[key], r[low], r[high], fmt) if isinstance(r[key], float) and math.isfinite(r[key]) else "-"


def walk_markdown(rows: Sequence[dict[str, Any]], *, budget: int, train_seeds: int, holdout: int, estimator: str,
                  noise: float, steps: int, template: str, note: str = "") -> str:
    headers = ["plant", "reading", "model error", "controller", "steps walked [95% CI]", "walked all [Wilson]",
               "fell [Wilson]", "MZSM (m) [95% CI]", "verdict"]
    body = []
    for r in rows:
        if r["skipped"]:
            body.append([r["plant"], r["reading"], f"{r['model_error']:.0%}", "-", "skipped: " + r["skipped"],
                         "", "", "", ""])
            continue
        body.append([r["plant"], r["reading"], f"{r['model_error']:.0%}", r["controller"],
                     _interval(r, "steps_walked", "steps_ci_low", "steps_ci_high", ".2f"),
                     _interval(r, "walked_all", "walked_all_ci_low", "walked_all_ci_high", ".2f"),
                     _interval(r, "fall_rate", "fall_ci_low", "fall_ci_high", ".2f"),
                     _interval(r, "mzsm", "mzsm_ci_low", "mzsm_ci_high", ".4f"), r["verdict"]])
    cells = [r for r in rows if r["controller"] == DIFFERENCE]
    better = sum(r["verdict"].startswith("T2 better") for r in cells)
    worse = sum(r["verdict"].startswith("T1 better") for r in cells)
    answer = (f"Answer over the {len(cells)} cell(s) that ran: T2 better in {better}, T1 better in {worse}, "
              f"not resolved in {len(cells) - better - worse}; {sum(bool(r['skipped']) for r in rows)} cell(s) "
              "skipped." if cells else "No cell ran: every cell was skipped (reasons in the table).")
    return "\n".join([
        "# Type-2 against type-1 at equal cost, on the preview walk", "",
        f"T1FLC and T2FLC tuned from the '{template}' preset by differential evolution with the same budget "
        f"({budget} evaluations of {train_seeds} walks of {steps} steps, training seeds 0-{train_seeds - 1}) and "
        f"objective (steps walked, then falls, then mean MZSM; t2biped.tuning.walk_objective); "
        f"{estimator.upper()} in the loop, w, v ~ N(0, {noise:g}). Every row on the same {holdout} held-out "
        f"seeds (1000-{1000 + holdout - 1}).", "", *([note, ""] if note else []), answer, "",
        markdown_table(headers, body, ["l", "l", "r", "l", "r", "r", "r", "r", "l"]), "",
        "- steps walked and MZSM (each walk's mean support-polygon margin): mean over the held-out walks, 95% "
        "t-interval; walked all, fell: Wilson 95% intervals. A run that raised walked 0 steps, fell, MZSM -h.",
        f"- {DIFFERENCE}: differences of the mean steps walked and of the mean MZSM, Welch 95% intervals; "
        "verdict: 'T2 better' / 'T1 better' when the steps interval excludes 0, else when the MZSM one does "
        "('(MZSM)'), else 'not resolved'.",
    ]) + "\n"
