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
(``save_runs``) and ``table3_runs.csv`` (one row per run of this
invocation). Every finished run is also kept in the results store
(``results.sqlite`` in the output folder, :mod:`.store`), from which
``resume=True`` completes an interrupted grid.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from ..choices import NOISE_READING_TEXT, NOISE_READINGS
from ..loop.registry import plant_kind
from .aggregate import STAT_COLUMNS, group_results, group_stats
from .configs import PAPER_NOISE, ConfigSpec, table3_configs
from .output import atomic_write_text, ensure_dir, fmt, fmt_ci, markdown_table, write_csv
from .result import ExperimentResult
from .runner import Backend, GridResult, RunSpec, run_grid
from .store import prepare_store

__all__ = ["table3_specs", "table3_rows", "run_table3", "write_table3", "Table3Result",
           "TABLE3_COLUMNS", "RUN_COLUMNS", "runs_rows", "partial_header", "run_line"]

TABLE3_COLUMNS = ["configuration", "display", "controller", "estimator", "preset", "reading", "plant",
                  "process_noise", "measurement_noise", "seeds", *STAT_COLUMNS,
                  "paper_mzsm", "first_error"]
RUN_COLUMNS = ["configuration", "controller", "estimator", "preset", "reading", "plant", "process_noise",
               "measurement_noise", "seed", "status", "diverged", "tipped", "first_tip_sample", "fell",
               "fall_time", "mzsm", "min_margin", "samples_outside", "n_samples", "frac_outside",
               "min_swing_clearance", "max_foot_pitch", "mse", "deduplicated", "time_run_s",
               "time_estimator_s", "error_type", "error", "record"]


def table3_specs(configs: Sequence[ConfigSpec], noises: Sequence[float], seeds: Sequence[int],
                 save_dir: str | Path | None = None, readings: Sequence[str] = ("model",),
                 plant: str = "rigid", filter_q: float | None = None,
                 sim_extra: dict[str, Any] | None = None) -> list[RunSpec]:
    """The grid: reading x configuration x noise level x seed (w and v at the same variance);
    ``sim_extra``: further SimConfig fields (model error, steps)."""
    options = {"save_dir": str(Path(save_dir).resolve())} if save_dir is not None else {}
    extra = {k: v for k, v in (sim_extra or {}).items() if k not in ("process_noise_on", "plant")}
    if filter_q is not None:
        extra["filter_process_noise"] = float(filter_q)
    return [RunSpec(config=c.sim_kwargs(noise, noise, process_noise_on=reading, plant=plant, **extra),
                    seed=int(seed),
                    group=c.label, options=options)
            for reading in readings for c in configs for noise in noises for seed in seeds]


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
                noises: Sequence[float], readings: Sequence[str] = ("model",)) -> list[dict[str, Any]]:
    """One row per (reading, configuration, noise), statistics over completed runs."""
    groups = group_results(grid.results, lambda r: (r.spec.config.get("process_noise_on", "model"), r.group,
                                                    float(r.spec.config["process_noise"])))
    rows = []
    for reading in readings:
        for c in configs:
            for noise in noises:
                results = groups.get((reading, c.label, float(noise)), [])
                plant = results[0].spec.config.get("plant", "rigid") if results else "rigid"
                row = {"configuration": c.label, "display": c.display, "controller": c.controller,
                       "estimator": c.estimator, "preset": c.preset if c.uses_flc else "",
                       "reading": reading, "plant": plant,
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
               "reading": c.get("process_noise_on", "model"), "plant": c.get("plant", "rigid"),
               "process_noise": c.get("process_noise"), "measurement_noise": c.get("measurement_noise"),
               "seed": r.seed, "status": "ok" if r.ok else "failed", "diverged": int(r.fell),
               "deduplicated": int(r.deduplicated),
               "time_run_s": r.timing.get("total_s"), "time_estimator_s": r.timing.get("estimator_s"),
               "error_type": r.error_type, "error": r.error, "record": r.saved}
        if r.ok:
            row.update({k: r.summary[k] for k in ("mzsm", "min_margin", "samples_outside", "n_samples",
                                                  "frac_outside", "mse", "first_tip_sample", "fall_time",
                                                  "min_swing_clearance", "max_foot_pitch")})
            row.update({k: int(r.summary[k]) for k in ("tipped", "fell")})
        if r.spec.kind == "replay":
            row["estimator"] = r.spec.options.get("replay_estimator")
            row["driver"] = c.get("estimator")
        out.append(row)
    return out


def partial_header(grid: GridResult) -> list[str]:
    """The first lines of an interrupted grid's Markdown ('PARTIAL: k of n
    runs ...' and a blank line); none for a complete grid."""
    line = grid.partial_line()
    return [line, ""] if line else []


def run_line(grid: GridResult) -> str:
    """'- Run on BACKEND, N runs in T s.' (and how many came from the store)."""
    stored = f" ({grid.n_from_store} taken from the results store)" if grid.n_from_store else ""
    retries = f"; {grid.retries} resubmission(s) after a worker died" if grid.retries else ""
    return f"- Run on {grid.backend}, {len(grid.results)} runs{stored} in {grid.wall_s:.1f} s{retries}."


def _noise_title(noise: float) -> str:
    if noise == 0.0:
        return "no noise"
    return f"w, v ~ N(0, {noise:g})"


def _rate(row: dict[str, Any]) -> str:
    """Tipped runs on the rigid plant; on a contact plant, the runs that fell."""
    if not row["n_ok"]:
        return "-"
    if not plant_kind(row.get("plant", "rigid")).tip_is_fall:
        return f"{row['n_fell']}/{row['n_ok']} [{row['fall_ci_low']:.2f}, {row['fall_ci_high']:.2f}]"
    return f"{row['n_tipped']}/{row['n_ok']} [{row['tip_ci_low']:.2f}, {row['tip_ci_high']:.2f}]"


def table3_markdown(rows: Sequence[dict[str, Any]], configs: Sequence[ConfigSpec],
                    noises: Sequence[float], grid: GridResult, n_seeds: int,
                    readings: Sequence[str] = ("model",)) -> str:
    by_key = {(row["reading"], row["configuration"], row["process_noise"]): row for row in rows}
    headers = ["configuration", "preset"]
    for noise in noises:
        t = _noise_title(noise)
        fall = "tipped [95% CI]" if plant_kind(rows[0]["plant"] if rows else "rigid").tip_is_fall \
            else "fell [95% CI]"
        headers += [f"MZSM (m), {t} [95% CI]", "paper", fall, "swing sole min (mm)", "ok/failed"]
    align = ["l", "l"] + ["r"] * (len(headers) - 2)
    plant = rows[0]["plant"] if rows else "rigid"
    fq = next((r.spec.config.get("filter_process_noise") for r in grid.results), None)
    q_text = "the paper's (Q = the w of the noise level)" if fq is None else f"{fq:g} on every component"
    lines = [*partial_header(grid),
             "# Table 3: mean ZMP stability margin (MZSM), per reading of the process noise", "",
             f"Plant: {plant}. Estimators' Q: {q_text}. One table per reading of where the paper's w enters; v always "
             "reaches the controllers through the measurement.", ""]
    for reading in readings:
        body = []
        for c in configs:
            cells = [c.display, c.preset if c.uses_flc else "-"]
            for noise in noises:
                row = by_key[(reading, c.label, float(noise))]
                clearance = row["min_swing_clearance_mean"]
                cells += [fmt_ci(row["mzsm_mean"], row["mzsm_ci_low"], row["mzsm_ci_high"]),
                          fmt(row["paper_mzsm"]) if row["paper_mzsm"] is not None else "-",
                          _rate(row), f"{1000 * clearance:+.1f}" if math.isfinite(clearance) else "-",
                          f"{row['n_ok']}/{row['n_failed']}"
                          + (f", {row['n_physical_fall']} fell" if row["n_physical_fall"] else "")
                          + (" (det.)" if row["deduplicated"] else "")]
            body.append(cells)
        lines += [f"## Reading `{reading}`: {NOISE_READING_TEXT.get(reading, reading)}", "",
                  markdown_table(headers, body, align), ""]
    lines += [
        f"- {n_seeds} seeds per cell (seeds {rows[0]['seeds'] if rows else ''}), the same seeds, "
        "hence the same noise draws, for every configuration and reading.",
        "- MZSM = (1/N) sum_k min(x_toe - x_zmp(k), x_zmp(k) - x_heel) over the samples "
        "of one step (eq. 34), from the **true** ZMP; mean over all completed runs, tipped or "
        "not, as in the paper, and 95% t-interval.",
        *(["- tipped: runs whose true ZMP left the sole at one sample or more. There the flat-foot "
           "assumption fails: a real foot rotates about its edge (a fall). Wilson 95% interval.",
           "- swing sole min: lowest height of the swing sole above the ground over the step, mean "
           "over runs (negative: the welded model lets the swing foot pass through the floor)."]
          if plant_kind(plant).tip_is_fall else
          ["- fell: runs that met the plant's fall criterion (the stance foot pitched beyond 10 deg, the hip "
           "sank below half the leg length, or the simulation diverged). Wilson 95% interval.",
           "- On this plant the true ZMP is the measured CoP of both feet and the margin is taken against the "
           "loaded soles (both soles in the step's first samples, where the rear foot still bears load). A "
           "fallen run's MZSM covers only the samples before its fall, often those first samples of double "
           "support, so it is not comparable with a run that walked the step: read the fall rates.",
           "- swing sole min: lowest height of the swing sole above the ground over the step, mean "
           "over runs (negative: the sole pressed into the soft floor)."]),
        "- ok/failed: runs completed / runs that failed (a diverged estimator or plant, listed "
        "below); 'N fell': runs whose stance foot was pulled off the ground (vertical reaction <= 0; "
        "the run stops there); (det.): a deterministic cell (no noise reaches it), run once and reported for "
        "every seed.",
        "- paper: Wang et al. (2013), Table 3 (no computed-torque-only row there; its fuzzy rows "
        "are shown beside both of our presets).",
        run_line(grid),
    ]
    failed = [row for row in rows if row["n_failed"]]
    if failed:
        lines += ["", "## Failed runs", ""]
        for row in failed:
            lines.append(f"- {row['reading']}: {row['configuration']}, {_noise_title(row['process_noise'])}: "
                         f"{row['n_failed']} of {row['n_runs']} failed ({row['n_diverged']} diverged); "
                         f"first: {row['first_error']}")
    return "\n".join(lines) + "\n"


#: Table 3's result (the one kind every grid experiment returns).
Table3Result = ExperimentResult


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
               progress: bool | None = None, configs: Sequence[ConfigSpec] | None = None,
               readings: Sequence[str] = NOISE_READINGS, plant: str = "rigid",
               filter_q: float | None = None, store: Any = True, resume: bool = False,
               fresh: bool = False, partial: bool = False,
               sim_extra: dict[str, Any] | None = None) -> Table3Result:
    """Run the Table 3 grid per reading, aggregate it and (with ``out_dir``) write the files.

    ``store``, ``resume``, ``fresh``: the results store
    (:func:`~t2biped.experiments.store.prepare_store`; by default
    ``out_dir/results.sqlite``). ``partial``: when SIGINT/SIGTERM stops the
    grid, aggregate and write the finished runs (the Markdown says PARTIAL;
    ``result.grid.interrupted`` is set) instead of raising
    :class:`~t2biped.experiments.runner.GridInterrupted`.
    """
    if n_seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {n_seeds}")
    if first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {first_seed}")
    readings = list(readings)
    configs = list(configs) if configs is not None else table3_configs(presets)
    noises = [float(n) for n in noises]
    seeds = range(first_seed, first_seed + n_seeds)
    if out_dir is not None:
        ensure_dir(out_dir)  # fail before the runs, not after
    if save_runs is not None:
        ensure_dir(save_runs)
    db = prepare_store(store, out_dir, resume=resume, fresh=fresh)
    specs = table3_specs(configs, noises, seeds, save_runs, readings, plant, filter_q, sim_extra)
    grid = run_grid(specs, backend, progress=progress, desc="table3", store=db, resume=resume,
                    partial=partial)
    rows = table3_rows(grid, configs, noises, readings)
    result = Table3Result(rows, grid, table3_markdown(rows, configs, noises, grid, n_seeds, readings))
    if out_dir is not None:
        write_table3(result, out_dir)
    return result
