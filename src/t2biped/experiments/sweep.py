"""MZSM against the noise variance: where each controller breaks.

For each chosen configuration and each variance on a log grid
(``min_var`` .. ``max_var``, ``points`` values), ``n_seeds`` runs. The
variance goes to both w and v (``vary="both"``, the paper's setting), or to
one of them with the other held at ``fixed`` (``vary="process"`` /
``"measurement"``): process noise acts on the true state and no estimator
can remove it, measurement noise is what the estimator is for, so the two
sweeps tell apart what the SRUKF can and cannot fix.

Per point: MZSM mean and 95% interval (true ZMP, successful runs), the
fraction of samples with the ZMP outside the sole, runs completed and
fallen. Per configuration, the break points: the smallest variance at which
the mean MZSM is negative (the ZMP outside the sole on average) and the
smallest at which at least one run, and at least half of the runs, fell.

Outputs: ``sweep.csv``, ``sweep.md``, ``sweep.png``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .aggregate import STAT_COLUMNS, group_results, group_stats
from .configs import PAPER_NOISE, ConfigSpec, parse_config_list
from .output import atomic_write_text, ensure_dir, fmt, fmt_ci, markdown_table, write_csv
from .result import ExperimentResult
from .runner import Backend, GridResult, RunSpec, run_grid
from .store import prepare_store
from .table3 import RUN_COLUMNS, partial_header, run_line, runs_rows

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

__all__ = ["DEFAULT_SWEEP_CONFIGS", "variance_grid", "sweep_specs", "sweep_rows",
           "break_points", "run_sweep", "SweepResult", "SWEEP_COLUMNS"]

DEFAULT_SWEEP_CONFIGS = "pid,ctc,t1flc,t2flc,t1flc+srukf,t2flc+srukf"
VARY = ("both", "process", "measurement")
SWEEP_COLUMNS = ["configuration", "display", "controller", "estimator", "preset", "vary", "variance",
                 "process_noise", "measurement_noise", "seeds", *STAT_COLUMNS, "first_error"]


def variance_grid(min_var: float, max_var: float, points: int) -> list[float]:
    """``points`` log-spaced variances from ``min_var`` to ``max_var``."""
    for name, value in (("--min", min_var), ("--max", max_var)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a variance > 0 (log scale), got {value!r}")
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"--points must be an integer >= 1, got {points!r}")
    if max_var < min_var:
        raise ValueError(f"--max ({max_var:g}) must be >= --min ({min_var:g})")
    if points == 1 or min_var == max_var:
        if min_var != max_var:
            raise ValueError("--points 1 needs --min equal to --max")
        if points != 1:
            raise ValueError(f"--min equals --max: --points must be 1, got {points} (the same variance "
                             "would be counted several times)")
        return [float(min_var)]
    return [float(v) for v in np.logspace(math.log10(min_var), math.log10(max_var), points)]


def _noises(variance: float, vary: str, fixed: float) -> tuple[float, float]:
    if vary == "both":
        return variance, variance
    if vary == "process":
        return variance, fixed
    return fixed, variance


def sweep_specs(configs: Sequence[ConfigSpec], variances: Sequence[float], seeds: Sequence[int], *,
                vary: str = "both", fixed: float = PAPER_NOISE,
                save_dir: str | Path | None = None, sim_extra: dict[str, Any] | None = None) -> list[RunSpec]:
    extra = dict(sim_extra or {})
    options = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    specs = []
    for c in configs:
        for v in variances:
            w, m = _noises(v, vary, fixed)
            specs += [RunSpec(c.sim_kwargs(w, m, **extra), int(s), group=c.label, options=options) for s in seeds]
    return specs


def sweep_rows(grid: GridResult, configs: Sequence[ConfigSpec], variances: Sequence[float], *,
               vary: str, fixed: float) -> list[dict[str, Any]]:
    groups = group_results(grid.results, lambda r: (r.group, float(r.spec.config["process_noise"]),
                                                    float(r.spec.config["measurement_noise"])))
    rows = []
    for c in configs:
        for v in variances:
            w, m = _noises(v, vary, fixed)
            row = {"configuration": c.label, "display": c.display, "controller": c.controller,
                   "estimator": c.estimator, "preset": c.preset if c.uses_flc else "", "vary": vary,
                   "variance": float(v), "process_noise": float(w), "measurement_noise": float(m)}
            row.update(group_stats(groups.get((c.label, float(w), float(m)), [])))
            rows.append(row)
    return rows


def break_points(rows: Sequence[dict[str, Any]], label: str) -> dict[str, float | None]:
    """Smallest variance with mean MZSM < 0, with a fall, with half the runs fallen."""
    mine = sorted((r for r in rows if r["configuration"] == label), key=lambda r: r["variance"])

    def first(pred) -> float | None:
        return next((r["variance"] for r in mine if pred(r)), None)

    return {
        "mzsm_negative": first(lambda r: r["n_ok"] > 0 and r["mzsm_mean"] < 0),
        "first_fall": first(lambda r: r["n_fell"] > 0),
        "half_fell": first(lambda r: r["n_runs"] > 0 and r["n_fell"] >= r["n_runs"] / 2),
    }


def _vary_text(vary: str, fixed: float) -> str:
    if vary == "both":
        return "variance of w and of v (both swept)"
    other = "v" if vary == "process" else "w"
    return f"variance of {'w' if vary == 'process' else 'v'} ({other} held at {fixed:g})"


def sweep_markdown(rows: Sequence[dict[str, Any]], configs: Sequence[ConfigSpec],
                   variances: Sequence[float], grid: GridResult, n_seeds: int, vary: str,
                   fixed: float) -> str:
    by = {(r["configuration"], r["variance"]): r for r in rows}
    headers = ["variance"] + [c.label for c in configs]
    body = []
    for v in variances:
        cells = [f"{v:.3g}"]
        for c in configs:
            r = by[(c.label, float(v))]
            cells.append(f"{fmt_ci(r['mzsm_mean'], r['mzsm_ci_low'], r['mzsm_ci_high'])} "
                         f"({r['n_ok']}/{r['n_runs']} ok)")
        body.append(cells)
    bp_rows = []
    for c in configs:
        bp = break_points(rows, c.label)
        bp_rows.append([c.label, *(fmt(bp[k], ".3g") if bp[k] is not None else "not in range"
                                   for k in ("mzsm_negative", "first_fall", "half_fell"))])
    lines = [
        *partial_header(grid),
        "# MZSM against noise",
        "",
        f"Swept: {_vary_text(vary, fixed)}. Cells: MZSM (m) from the true ZMP, mean "
        "[95% CI] over the successful runs, and runs completed / runs.",
        "",
        markdown_table(headers, body),
        "",
        "## Where each configuration breaks",
        "",
        markdown_table(["configuration", "mean MZSM < 0 from", "first fall at", "half the runs fell from"],
                       bp_rows),
        "",
        f"- {n_seeds} seeds per point (seeds {rows[0]['seeds'] if rows else ''}), the same seeds for "
        "every configuration and variance.",
        "- mean MZSM < 0: the true ZMP is, on average over the step, outside the sole. A fall: "
        "the stance foot's vertical reaction became <= 0 (SimulationError); such runs are left "
        "out of the MZSM statistics.",
        "- Process noise w acts on the true state: no estimator removes it, so it sets a floor "
        "under every configuration; try --vary process / --vary measurement to separate the two.",
        run_line(grid),
    ]
    return "\n".join(lines) + "\n"


@dataclass(kw_only=True)
class SweepResult(ExperimentResult):
    breaks: dict[str, dict[str, float | None]]
    """Per configuration, where its MZSM crosses zero (:func:`break_points`)."""


def run_sweep(configs: str | Sequence[str] | Sequence[ConfigSpec] = DEFAULT_SWEEP_CONFIGS, *,
              min_var: float = 1e-6, max_var: float = 1e-2, points: int = 9, n_seeds: int = 20,
              first_seed: int = 0, vary: str = "both", fixed: float = PAPER_NOISE,
              backend: Backend | None = None, out_dir: str | Path | None = None,
              save_runs: str | Path | None = None, progress: bool | None = None,
              sim_extra: dict[str, Any] | None = None, store: Any = True, resume: bool = False,
              fresh: bool = False, partial: bool = False) -> SweepResult:
    """Run the sweep grid; with ``out_dir`` write sweep.csv, sweep.md, sweep.png.

    ``store``, ``resume``, ``fresh``, ``partial``: as in
    :func:`~t2biped.experiments.table3.run_table3`.
    """
    from .plots import sweep_figure

    if isinstance(configs, str) or (configs and isinstance(list(configs)[0], str)):
        configs = parse_config_list(configs)  # type: ignore[arg-type]
    configs = list(configs)
    if not configs:
        raise ValueError("--configs: no configuration given")
    if vary not in VARY:
        raise ValueError(f"--vary must be one of {', '.join(VARY)}, got {vary!r}")
    if not (math.isfinite(fixed) and fixed >= 0):
        raise ValueError(f"--fixed must be a variance >= 0, got {fixed!r}")
    if n_seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {n_seeds}")
    if first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {first_seed}")
    variances = variance_grid(min_var, max_var, points)
    if out_dir is not None:
        ensure_dir(out_dir)  # fail before the runs, not after
    if save_runs is not None:
        ensure_dir(save_runs)
    seeds = range(first_seed, first_seed + n_seeds)
    db = prepare_store(store, out_dir, resume=resume, fresh=fresh)
    specs = sweep_specs(configs, variances, seeds, vary=vary, fixed=fixed, save_dir=save_runs,
                        sim_extra=sim_extra)
    grid = run_grid(specs, backend, progress=progress, desc="sweep", store=db, resume=resume,
                    partial=partial)
    rows = sweep_rows(grid, configs, variances, vary=vary, fixed=fixed)
    breaks = {c.label: break_points(rows, c.label) for c in configs}
    result = SweepResult(rows, grid, sweep_markdown(rows, configs, variances, grid, n_seeds, vary, fixed),
                         breaks=breaks)
    if out_dir is not None:
        out = ensure_dir(out_dir)
        xlabel = {"both": "variance of w and v", "process": f"variance of w (v at {fixed:g})",
                  "measurement": f"variance of v (w at {fixed:g})"}[vary]
        result.files = [
            write_csv(out / "sweep.csv", rows, SWEEP_COLUMNS),
            atomic_write_text(out / "sweep.md", result.markdown),
            write_csv(out / "sweep_runs.csv", runs_rows(grid), RUN_COLUMNS),
            sweep_figure(rows, [c.label for c in configs], out / "sweep.png", xlabel=xlabel,
                         paper_noise=PAPER_NOISE if min_var <= PAPER_NOISE <= max_var else None),
        ]
    return result
