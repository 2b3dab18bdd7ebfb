"""Table 3: mean ZMP stability margin of every controller configuration.

Every configuration of the walking loop (PID; computed torque alone; T1FLC
and T2FLC without and with the SRUKF, for each fuzzy preset), at each noise
level (default: none and the paper's w, v ~ N(0, 1e-3 I)), over ``n_seeds``
seeds. Seeds are shared by all configurations: ``simulate`` draws w and v
from the seed alone, so every configuration meets the same noise (common
random numbers), which makes their differences sharper than independent
draws would.

Per cell: MZSM (eq. 34, from the *true* ZMP) mean and 95% t-interval, the
fraction of samples with the true ZMP outside the sole, the number of runs
that completed and that failed (a robot that falls raises SimulationError),
and the paper's Table 3 value. Statistics are over the successful runs.

Outputs: ``table3.csv`` (one row per configuration and noise level, full
precision), ``table3.md`` (the paper's layout: a row per configuration, a
column group per noise level), and optionally every run record
(``save_runs``) and ``table3_runs.csv`` (one row per run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from .aggregate import STAT_COLUMNS, group_results, group_stats
from .configs import PAPER_NOISE, ConfigSpec, table3_configs
from .output import ensure_dir, fmt, fmt_ci, markdown_table, write_csv, atomic_write_text
from .runner import Backend, GridResult, RunSpec, run_grid

__all__ = ["table3_specs", "table3_rows", "run_table3", "write_table3", "Table3Result",
           "TABLE3_COLUMNS", "RUN_COLUMNS", "runs_rows"]

TABLE3_COLUMNS = ["configuration", "display", "controller", "estimator", "preset",
                  "process_noise", "measurement_noise", "seeds", *STAT_COLUMNS,
                  "paper_mzsm", "first_error"]
RUN_COLUMNS = ["configuration", "controller", "estimator", "preset", "process_noise",
               "measurement_noise", "seed", "status", "fell", "mzsm", "min_margin",
               "samples_outside", "n_samples", "frac_outside", "mse", "time_run_s",
               "time_estimator_s", "error_type", "error", "record"]


def table3_specs(configs: Sequence[ConfigSpec], noises: Sequence[float], seeds: Sequence[int],
                 save_dir: str | Path | None = None) -> list[RunSpec]:
    """The grid: configuration x noise level x seed (w and v at the same variance)."""
    options = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    return [RunSpec(config=c.sim_kwargs(noise, noise), seed=int(seed), group=c.label, options=options)
            for c in configs for noise in noises for seed in seeds]


def paper_value(config: ConfigSpec, noise: float) -> float | None:
    """The paper's Table 3 entry for this configuration and noise level."""
    values = config.paper_table3
    if values is None:
        return None
    if noise == 0.0:
        return values[0]
    if math.isclose(noise, PAPER_NOISE, rel_tol=1e-12):
        return values[1]
    return None


def table3_rows(grid: GridResult, configs: Sequence[ConfigSpec],
                noises: Sequence[float]) -> list[dict[str, Any]]:
    """One row per (configuration, noise), statistics over successful runs."""
    groups = group_results(grid.results, lambda r: (r.group, float(r.spec.config["process_noise"])))
    rows = []
    for c in configs:
        for noise in noises:
            results = groups.get((c.label, float(noise)), [])
            row = {"configuration": c.label, "display": c.display, "controller": c.controller,
                   "estimator": c.estimator, "preset": c.preset if c.uses_flc else "",
                   "process_noise": float(noise), "measurement_noise": float(noise),
                   "paper_mzsm": paper_value(c, noise)}
            row.update(group_stats(results))
            rows.append(row)
    return rows


def runs_rows(grid: GridResult) -> list[dict[str, Any]]:
    """One row per run (successful or not), for the ``*_runs.csv`` files."""
    out = []
    for r in grid.results:
        c = r.spec.config
        row = {"configuration": r.group, "controller": c.get("controller"),
               "estimator": c.get("estimator"), "preset": c.get("preset"),
               "process_noise": c.get("process_noise"), "measurement_noise": c.get("measurement_noise"),
               "seed": r.seed, "status": "ok" if r.ok else "failed", "fell": int(r.fell),
               "time_run_s": r.timing.get("total_s"), "time_estimator_s": r.timing.get("estimator_s"),
               "error_type": r.error_type, "error": r.error, "record": r.saved}
        if r.ok:
            row.update({k: r.summary[k] for k in ("mzsm", "min_margin", "samples_outside",
                                                  "n_samples", "frac_outside", "mse")})
        if r.spec.kind == "replay":
            row["estimator"] = r.spec.options.get("replay_estimator")
            row["driver"] = c.get("estimator")
        out.append(row)
    return out


def _noise_title(noise: float) -> str:
    if noise == 0.0:
        return "no noise"
    return f"w, v ~ N(0, {noise:g})"


def table3_markdown(rows: Sequence[dict[str, Any]], configs: Sequence[ConfigSpec],
                    noises: Sequence[float], grid: GridResult, n_seeds: int) -> str:
    by_key = {(row["configuration"], row["process_noise"]): row for row in rows}
    headers = ["configuration", "preset"]
    for noise in noises:
        t = _noise_title(noise)
        headers += [f"MZSM (m), {t} [95% CI]", "paper", "ZMP outside (fraction)", "ok/failed"]
    body = []
    for c in configs:
        cells = [c.display, c.preset if c.uses_flc else "-"]
        for noise in noises:
            row = by_key[(c.label, float(noise))]
            cells += [fmt_ci(row["mzsm_mean"], row["mzsm_ci_low"], row["mzsm_ci_high"]),
                      fmt(row["paper_mzsm"]) if row["paper_mzsm"] is not None else "-",
                      fmt_ci(row["frac_outside_mean"], row["frac_outside_ci_low"],
                             row["frac_outside_ci_high"], ".3f"),
                      f"{row['n_ok']}/{row['n_failed']}"]
        body.append(cells)
    align = ["l", "l"] + ["r"] * (len(headers) - 2)
    lines = [
        "# Table 3: mean ZMP stability margin (MZSM)",
        "",
        markdown_table(headers, body, align),
        "",
        f"- {n_seeds} seeds per cell (seeds {rows[0]['seeds'] if rows else ''}), the same seeds, "
        "hence the same noise draws, for every configuration.",
        "- MZSM = (1/N) sum_k min(x_toe - x_zmp(k), x_zmp(k) - x_heel) over the N = 41 samples "
        "of one step (eq. 34), from the **true** ZMP; mean over runs and 95% t-interval "
        "(mean +/- t(0.975, n-1) s / sqrt(n)).",
        "- ZMP outside: fraction of a run's samples whose true ZMP lies outside the sole "
        "(margin < 0), averaged over runs.",
        "- ok/failed: runs completed / runs that raised. **Statistics are over the successful "
        "runs only**; a failed run is one where the robot fell (the stance foot's vertical "
        "reaction became <= 0, SimulationError) or, rarely, another error (listed below).",
        "- paper: Wang et al. (2013), Table 3 (no computed-torque-only row there; its fuzzy rows "
        "are shown beside both of our presets). Noise-free runs are deterministic: every seed "
        "gives the same run, so their intervals have zero width.",
        f"- Run on {grid.backend}, {len(grid.results)} runs in {grid.wall_s:.1f} s.",
    ]
    failed = [row for row in rows if row["n_failed"]]
    if failed:
        lines += ["", "## Failed runs", ""]
        for row in failed:
            other = row["n_failed"] - row["n_fell"]
            lines.append(f"- {row['configuration']}, {_noise_title(row['process_noise'])}: "
                         f"{row['n_failed']} of {row['n_runs']} failed ({row['n_fell']} fell"
                         f"{f', {other} other errors' if other else ''}); first: {row['first_error']}")
    return "\n".join(lines) + "\n"


@dataclass
class Table3Result:
    rows: list[dict[str, Any]]
    grid: GridResult
    markdown: str
    files: list[Path] = field(default_factory=list)


def write_table3(result: Table3Result, out_dir: str | Path, write_runs: bool = True) -> list[Path]:
    out = ensure_dir(out_dir)
    files = [write_csv(out / "table3.csv", result.rows, TABLE3_COLUMNS),
             atomic_write_text(out / "table3.md", result.markdown)]
    if write_runs:
        files.append(write_csv(out / "table3_runs.csv", runs_rows(result.grid), RUN_COLUMNS))
    result.files = files
    return files


def run_table3(n_seeds: int = 100, *, first_seed: int = 0, presets: Sequence[str] = ("paper", "calibrated"),
               noises: Sequence[float] = (0.0, PAPER_NOISE), backend: Backend | None = None,
               out_dir: str | Path | None = None, save_runs: str | Path | None = None,
               progress: bool | None = None, configs: Sequence[ConfigSpec] | None = None) -> Table3Result:
    """Run the Table 3 grid, aggregate it and (with ``out_dir``) write the files."""
    if n_seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {n_seeds}")
    if first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {first_seed}")
    configs = list(configs) if configs is not None else table3_configs(presets)
    noises = [float(n) for n in noises]
    seeds = range(first_seed, first_seed + n_seeds)
    if out_dir is not None:
        ensure_dir(out_dir)  # fail before the runs, not after
    if save_runs is not None:
        ensure_dir(save_runs)
    specs = table3_specs(configs, noises, seeds, save_runs)
    grid = run_grid(specs, backend, progress=progress, desc="table3")
    rows = table3_rows(grid, configs, noises)
    result = Table3Result(rows, grid, table3_markdown(rows, configs, noises, grid, n_seeds))
    if out_dir is not None:
        write_table3(result, out_dir)
    return result
