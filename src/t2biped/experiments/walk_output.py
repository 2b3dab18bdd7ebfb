"""What both walk grids share (:mod:`.walk`, the paper's step; :mod:`.walk_preview`, the preview gait):
the result, the run-and-write tail (results store, ``walk.csv`` / ``walk.md`` / ``survival.png``) and
the lines that say why the runs ended."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from .aggregate import group_results
from .configs import PAPER_NOISE
from .output import atomic_write_text, ensure_dir, write_csv
from .plots import survival_figure
from .result import ExperimentResult
from .runner import Backend, GridResult, RunSpec, run_grid
from .store import prepare_store

__all__ = ["WalkResult", "run_and_write", "ended_by", "noise_line", "endings_line", "walk_cells"]


def walk_cells(grid: GridResult, configs: Sequence[Any], readings: Sequence[str],
               plants: Sequence[str]) -> Iterator[tuple[str, str, Any, list[Any]]]:
    """(plant, reading, configuration, its results) of a walk grid, in table order (plant, reading, config)."""
    groups = group_results(grid.results, lambda r: (r.spec.config["plant"], r.spec.config["process_noise_on"],
                                                    r.group))
    for plant in plants:
        for reading in readings:
            for c in configs:
                yield plant, reading, c, groups.get((plant, reading, c.label), [])


#: A walk grid's result (the one kind every grid experiment returns).
WalkResult = ExperimentResult


def run_and_write(specs: Sequence[RunSpec], rows_of: Any, markdown: Any, columns: Sequence[str], *,
                  backend: Backend | None, out_dir: str | Path | None, progress: bool | None, store: Any,
                  resume: bool, fresh: bool, partial: bool) -> WalkResult:
    """Run a walk grid through the results store; with ``out_dir`` write walk.csv, walk.md, survival.png."""
    db = prepare_store(store, out_dir, resume=resume, fresh=fresh)
    grid = run_grid(specs, backend, progress=progress, desc="walk", store=db, resume=resume, partial=partial)
    rows = rows_of(grid)
    result = ExperimentResult(rows, grid, markdown(rows, grid))
    if out_dir is not None:
        out = ensure_dir(out_dir)
        result.files = [write_csv(out / "walk.csv", rows, columns),
                        atomic_write_text(out / "walk.md", result.markdown),
                        survival_figure(rows, out / "survival.png")]
    return result


def ended_by(row: dict[str, Any]) -> str:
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
    rows = [r for r in rows if r["n_ok"]]
    tips, falls, done = (sum(r[k] for r in rows) for k in ("ended_tip", "ended_fall", "walked_all"))
    median = np.median([r["steps_walked_mean"] for r in rows]) if rows else math.nan
    return (f"walk: {tips} runs ended by a tip, {falls} by a fall, {done} walked every step "
            f"(median over cells of the mean steps walked: {median:.2f}). {noise_line(rows)}")
