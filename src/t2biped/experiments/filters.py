"""Figure 3 and Figure 4: accuracy and cost of EKF, UKF, SRUKF and PF.

Two modes:

* closed loop (default, the paper's): for each estimator, the loop of
  Figure 2 with that estimator feeding the controller (T2FLC by default),
  at the paper's noise, over ``n_seeds`` seeds. An estimator that misleads
  the controller makes the robot fall; such runs are counted as failed and
  leave no error to average.
* replay (``driver="srukf"``, CLI ``--driver srukf``): every run is driven by
  the ``driver`` estimator; each estimator under test is then replayed on
  that run's measurements and torques (:mod:`.replay`), so all of them are
  compared on the same data and none can make the robot fall.

Per estimator: per-joint MSE by the paper's formula, MSE_j = (1/Nr) sum_r
(1/N) sum_k [x_j(k) - x^_j,r(k)]^2 (the per-sample reading, see
``t2biped.sim.run_metrics``), and its mean over the six joints (``mse``, our
"total", compared with the paper's single number); the time spent in the
estimator's predict + update per run and per sample, and the wall time of
a whole run (simulation included). Timings depend on the machine and on
how many runs share it (``--jobs 1`` gives the cleanest numbers).

Outputs: ``filters.csv``, ``filters.md``, ``figure3.png`` (six joints, true
vs estimated, with the measurement, for the first successful seed of the
SRUKF -- or of the first estimator if the SRUKF is not among them) and
``figure4.png`` (MSE and time bars beside the paper's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .aggregate import STAT_COLUMNS, group_results, group_stats
from .configs import (
    FIGURE3_JOINTS,
    PAPER_FIG4_MSE,
    PAPER_FIG4_NOTE,
    PAPER_FIG4_TIME,
    PAPER_NOISE,
    ConfigSpec,
    figure3_estimator,
)
from .output import atomic_write_text, ensure_dir, fmt, fmt_ci, markdown_table, write_csv
from .plots import figure3, figure4, placeholder_figure
from .result import ExperimentResult
from .runner import _KINDS, Backend, GridResult, RunSpec, run_grid
from .store import prepare_store
from .table3 import RUN_COLUMNS, partial_header, run_line, runs_rows

__all__ = ["FILTERS", "filters_specs", "filters_rows", "run_filters", "FiltersResult",
           "FILTERS_COLUMNS", "figure3_record"]

FILTERS = ("ekf", "ukf", "srukf", "pf", "pf-optimal")
FILTERS_COLUMNS = ["estimator", "mode", "driver", "controller", "preset", "process_noise",
                   "measurement_noise", "n_particles", "seeds", *STAT_COLUMNS, "mse_sum_joints",
                   "paper_mse", "paper_time_low_s", "paper_time_high_s", "first_error"]


def filters_specs(estimators: Sequence[str], seeds: Sequence[int], *, controller: str = "t2flc",
                  preset: str = "paper", noise: float = PAPER_NOISE, n_particles: int = 200,
                  driver: str | None = None, save_dir: str | Path | None = None,
                  sim_extra: dict[str, Any] | None = None) -> list[RunSpec]:
    """Specs of the filters grid; ``sim_extra``: further SimConfig fields (reading, plant)."""
    extra = dict(sim_extra or {})
    options: dict[str, Any] = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    specs = []
    for est in estimators:
        if driver is None:
            cfg = ConfigSpec(controller, est, preset).sim_kwargs(noise, noise, n_particles=n_particles, **extra)
            specs += [RunSpec(cfg, int(s), group=est, options=options) for s in seeds]
        else:
            cfg = ConfigSpec(controller, driver, preset).sim_kwargs(noise, noise, n_particles=n_particles, **extra)
            opts = dict(options, replay_estimator=est)
            specs += [RunSpec(cfg, int(s), group=est, kind="replay", options=opts) for s in seeds]
    return specs


def filters_rows(grid: GridResult, estimators: Sequence[str], *, controller: str, preset: str,
                 noise: float, n_particles: int, driver: str | None) -> list[dict[str, Any]]:
    groups = group_results(grid.results, lambda r: r.group)
    rows = []
    for est in estimators:
        row: dict[str, Any] = {
            "estimator": est, "mode": "closed loop" if driver is None else "replay",
            "driver": est if driver is None else driver, "controller": controller, "preset": preset,
            "process_noise": float(noise), "measurement_noise": float(noise),
            "n_particles": n_particles if est.startswith("pf") else None,
            "paper_mse": PAPER_FIG4_MSE.get(est),
            "paper_time_low_s": PAPER_FIG4_TIME.get(est, (None, None))[0],
            "paper_time_high_s": PAPER_FIG4_TIME.get(est, (None, None))[1],
        }
        row.update(group_stats(groups.get(est, [])))
        joints = [row[f"mse_joint{j + 1}"] for j in range(6)]
        row["mse_sum_joints"] = math.fsum(joints) if all(math.isfinite(v) for v in joints) else math.nan
        rows.append(row)
    return rows


def _paper_time(row: dict[str, Any]) -> str:
    lo, hi = row["paper_time_low_s"], row["paper_time_high_s"]
    if lo is None:
        return "-"
    return f"{lo:.2f}" if lo == hi else f"{lo:.2f}-{hi:.2f} (all three)"


def filters_markdown(rows: Sequence[dict[str, Any]], grid: GridResult, n_seeds: int,
                     figure3_note: str) -> str:
    r0 = rows[0]
    mode = r0["mode"]
    headers = ["estimator", "ok/failed", "MSE (rad^2) [95% CI]", "paper MSE",
               *[f"MSE {name}" for name in FIGURE3_JOINTS],
               "estimator time per run (s) [95% CI]", "per sample (ms)", "whole run (s)",
               "paper time per run (s)"]
    body = []
    for row in rows:
        paper_mse = row["paper_mse"]
        body.append([
            row["estimator"].upper() + (f" ({row['n_particles']} particles)" if row["n_particles"] else ""),
            f"{row['n_ok']}/{row['n_failed']}",
            fmt_ci(row["mse_mean"], row["mse_ci_low"], row["mse_ci_high"], ".3e"),
            fmt(paper_mse, ".1e") if paper_mse is not None else PAPER_FIG4_NOTE.get(row["estimator"], "-"),
            *[fmt(row[f"mse_joint{j + 1}"], ".2e") for j in range(6)],
            fmt_ci(row["time_estimator_mean_s"], row["time_estimator_ci_low_s"],
                   row["time_estimator_ci_high_s"], ".4f"),
            fmt(row["time_estimator_per_sample_s"] * 1e3 if math.isfinite(row["time_estimator_per_sample_s"])
                else math.nan, ".3f"),
            fmt(row["time_run_mean_s"], ".3f"),
            _paper_time(row),
        ])
    loop = (f"closed loop: each estimator drives its own loop ({r0['controller'].upper()}, "
            f"preset {r0['preset']})" if mode == "closed loop" else
            f"replay: every run driven by {r0['driver'].upper()} + {r0['controller'].upper()} "
            f"(preset {r0['preset']}); each estimator replayed on that run's measurements and torques")
    noise = r0["process_noise"]
    lines = [
        *partial_header(grid),
        "# Figure 4: estimation error and cost of EKF, UKF, SRUKF and PF",
        "",
        markdown_table(headers, body),
        "",
        f"- {n_seeds} runs per estimator (seeds {r0['seeds']}), w, v ~ N(0, {noise:g} I); {loop}.",
        "- MSE by the paper's formula read per sample: MSE_j = (1/Nr) sum_r (1/N) sum_k "
        "[x_j(k) - x^_j,r(k)]^2 over the N = 41 samples of a run and the Nr successful runs, "
        "x^ the a posteriori estimate; the MSE column is its mean over the six joints "
        "(filters.csv also has the sum, mse_sum_joints).",
        "- Estimator time: wall time spent in the estimator's predict + update calls per run "
        "(per sample: one update and one predict); whole run: the full simulate() call "
        "(plant, controller, ZMP and estimator). Python/NumPy on this machine vs the paper's "
        "MATLAB 7.0 (2013): compare ratios between estimators, not absolute values.",
        "- ok/failed: a failed run is one where the robot fell (SimulationError) or the "
        "estimator raised; statistics are over the successful runs only.",
        f"- {figure3_note}",
        run_line(grid),
    ]
    failed = [row for row in rows if row["n_failed"]]
    if failed:
        lines += ["", "## Failed runs", ""]
        for row in failed:
            lines.append(f"- {row['estimator']}: {row['n_failed']} of {row['n_runs']} failed "
                         f"({row['n_fell']} fell); first: {row['first_error']}")
    return "\n".join(lines) + "\n"


def figure3_record(grid: GridResult, estimator: str):
    """The full record of the first successful run of ``estimator`` in the
    grid, recomputed here from its spec (runs are deterministic in their
    seed), or None when all its runs failed."""
    for r in grid.results:
        if r.group == estimator and r.ok:
            _, _, record = _KINDS[r.spec.kind](r.spec)
            return record
    return None


@dataclass(kw_only=True)
class FiltersResult(ExperimentResult):
    figure3_estimator: str
    """The estimator whose run Figure 3 draws."""
    figure3_seed: int | None
    """Its seed (the first successful run), None when every run failed."""


def run_filters(n_seeds: int = 100, *, first_seed: int = 0, estimators: Sequence[str] = FILTERS,
                controller: str = "t2flc", preset: str = "paper", noise: float = PAPER_NOISE,
                n_particles: int = 200, driver: str | None = None, backend: Backend | None = None,
                out_dir: str | Path | None = None, save_runs: str | Path | None = None,
                progress: bool | None = None, sim_extra: dict[str, Any] | None = None,
                store: Any = True, resume: bool = False, fresh: bool = False,
                partial: bool = False) -> FiltersResult:
    """Run the filters grid; with ``out_dir`` write CSV, Markdown, Figures 3 and 4.

    ``store``, ``resume``, ``fresh``, ``partial``: as in
    :func:`~t2biped.experiments.table3.run_table3`.
    """

    if n_seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {n_seeds}")
    if first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {first_seed}")
    if isinstance(n_particles, bool) or not isinstance(n_particles, int) or n_particles < 1:
        raise ValueError(f"--particles must be an integer >= 1, got {n_particles!r}")
    estimators = list(estimators)
    if not estimators:
        raise ValueError("--estimators: give at least one of " + ", ".join(FILTERS))
    for est in estimators:
        if est not in FILTERS:
            raise ValueError(f"--estimators: unknown estimator {est!r}; choose from {', '.join(FILTERS)}")
    if len(set(estimators)) != len(estimators):
        raise ValueError("--estimators: an estimator is given twice")
    if driver is not None and driver not in FILTERS:
        raise ValueError(f"--driver: unknown estimator {driver!r}; choose from {', '.join(FILTERS)}")
    ConfigSpec(controller, estimators[0], preset)  # validates controller and preset
    if out_dir is not None:
        ensure_dir(out_dir)  # fail before the runs, not after
    if save_runs is not None:
        ensure_dir(save_runs)
    seeds = range(first_seed, first_seed + n_seeds)
    db = prepare_store(store, out_dir, resume=resume, fresh=fresh)
    specs = filters_specs(estimators, seeds, controller=controller, preset=preset, noise=noise,
                          n_particles=n_particles, driver=driver, save_dir=save_runs, sim_extra=sim_extra)
    grid = run_grid(specs, backend, progress=progress, desc="filters", store=db, resume=resume,
                    partial=partial)
    rows = filters_rows(grid, estimators, controller=controller, preset=preset, noise=noise,
                        n_particles=n_particles, driver=driver)
    fig_est = figure3_estimator(estimators)
    record = figure3_record(grid, fig_est)
    fig_seed = None if record is None else record.seed
    note = (f"figure3.png: the {fig_est.upper()} run of seed {fig_seed}, the first successful one."
            if record is not None else f"figure3.png: every {fig_est.upper()} run failed; no figure.")
    result = FiltersResult(rows, grid, filters_markdown(rows, grid, n_seeds, note), figure3_estimator=fig_est,
                           figure3_seed=fig_seed)
    if out_dir is not None:
        out = ensure_dir(out_dir)
        files = [write_csv(out / "filters.csv", rows, FILTERS_COLUMNS),
                 atomic_write_text(out / "filters.md", result.markdown),
                 write_csv(out / "filters_runs.csv", runs_rows(grid), RUN_COLUMNS + ["driver"])]
        if record is not None:
            extra = f", {controller.upper()} ({preset}), w, v ~ N(0, {noise:g})"
            if driver is not None:
                extra += f", loop driven by {driver.upper()}"
            files.append(figure3(record, out / "figure3.png", estimator=fig_est, title_extra=extra))
        else:
            files.append(placeholder_figure(out / "figure3.png", "Figure 3",
                                            f"every {fig_est.upper()} run failed (the robot fell)"))
        files.append(figure4(rows, out / "figure4.png"))
        result.files = files
    return result
