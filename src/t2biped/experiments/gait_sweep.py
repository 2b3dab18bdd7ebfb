"""The preview walk's feasible region: steps walked and margins over a gait grid.

For every step length, double-support fraction, time per step and CoM
height of the grid and every plant, one noise-free walk of ``steps`` steps
(:func:`t2biped.walk.loop.walk_preview`, the default whole-body computed
torque). The double-support time is the fraction of the time per step
rounded to the 25 ms sample grid (the actual fraction is in the table); a
setting the legs cannot reach is a cell of its own ("out of reach").

Outputs: ``gait_sweep.csv`` (one row per walk), ``gait_sweep.md`` and
``gait_sweep.png`` (a heat map per plant, time per step and CoM height:
steps walked as the colour, the minimum single-support CoP margin in mm
written in each cell). ``t2biped walk-sweep`` runs it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..gaits.preview import PreviewGaitParams
from ..walk.loop import walk_preview
from .output import atomic_write_text, ensure_dir, markdown_table, save_figure, write_csv
from .plots import _figure

__all__ = ["GAIT_SWEEP_COLUMNS", "gait_sweep", "write_gait_sweep", "gait_sweep_figure"]

GAIT_SWEEP_COLUMNS = ["plant", "step_length", "step_time", "double_support_fraction", "double_support",
                      "com_height", "steps", "steps_walked", "fell", "reachable", "min_margin_single",
                      "max_flat_foot_pitch_deg", "scuffs", "speed", "fall_cause"]


def _round_to(value: float, grid: float) -> float:
    return round(round(value / grid) * grid, 12)


def gait_sweep(step_lengths: Sequence[float] = (0.04, 0.06, 0.08, 0.10, 0.12, 0.14),
               ds_fractions: Sequence[float] = (0.1, 0.2, 0.25, 0.3, 0.4),
               step_times: Sequence[float] = (0.8,), com_heights: Sequence[float] = (0.26,),
               plants: Sequence[str] = ("mujoco", "rigid"), steps: int = 10, progress=None) -> list[dict[str, Any]]:
    """One row per (plant, step time, CoM height, step length, double-support fraction)."""

    rows = []
    T = PreviewGaitParams().sample_time
    for plant in plants:
        for st in step_times:
            for zc in com_heights:
                for L in step_lengths:
                    for f in ds_fractions:
                        ds = _round_to(f * st, T)
                        ss = _round_to(st - ds, T)
                        row: dict[str, Any] = {"plant": plant, "step_length": float(L), "step_time": float(st),
                                               "double_support_fraction": ds / (ss + ds), "double_support": ds,
                                               "com_height": float(zc), "steps": int(steps)}
                        try:
                            r = walk_preview(PreviewGaitParams(steps=steps, step_length=L, single_support=ss,
                                                               double_support=ds, com_height=zc), plant)
                        except ValueError as exc:  # the plan's IK cannot reach, or the fixed point fails
                            row.update(steps_walked=0, fell=False, reachable=False, min_margin_single=math.nan,
                                       max_flat_foot_pitch_deg=math.nan, scuffs=0, speed=math.nan,
                                       fall_cause=f"cannot plan: {str(exc).split(':')[0]}")
                        else:
                            s = r.summary
                            row.update(steps_walked=s["steps_walked"], fell=s["fell"], reachable=True,
                                       min_margin_single=s["min_margin_single"],
                                       max_flat_foot_pitch_deg=s["max_flat_foot_pitch_deg"], scuffs=s["scuffs"],
                                       speed=s["speed"], fall_cause=s["fall_cause"])
                        rows.append(row)
                        if progress is not None:
                            progress(row)
    return rows


def gait_sweep_figure(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Heat maps of steps walked (colour) with the min single-support margin (mm) in each cell."""

    panels = sorted({(r["plant"], r["step_time"], r["com_height"]) for r in rows})
    lengths = sorted({r["step_length"] for r in rows})
    fracs = sorted({r["double_support_fraction"] for r in rows})
    fig = _figure(4.2 * len(panels), 3.8)
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (plant, st, zc) in zip(axes, panels):
        walked = np.full((len(fracs), len(lengths)), np.nan)
        for r in rows:
            if (r["plant"], r["step_time"], r["com_height"]) != (plant, st, zc):
                continue
            i, j = fracs.index(r["double_support_fraction"]), lengths.index(r["step_length"])
            walked[i, j] = r["steps_walked"] if r["reachable"] else np.nan
            label = (f"{1000 * r['min_margin_single']:.0f}" if r["reachable"] and np.isfinite(r["min_margin_single"])
                     else "reach")
            ax.text(j, i, label, ha="center", va="center", fontsize=8)
        steps = max(r["steps"] for r in rows)
        im = ax.imshow(walked, origin="lower", cmap="RdYlGn", vmin=0, vmax=steps, aspect="auto")
        ax.set_xticks(range(len(lengths)), [f"{v:.2f}" for v in lengths])
        ax.set_yticks(range(len(fracs)), [f"{100 * v:.0f}%" for v in fracs])
        ax.set_xlabel("step length (m)")
        ax.set_ylabel("double support")
        ax.set_title(f"{plant}, {st:g} s/step, CoM {zc:g} m", fontsize=9)
    fig.subplots_adjust(wspace=0.35)
    fig.colorbar(im, ax=list(axes), label=f"steps walked of {steps} (cells: min SS CoP margin, mm)")
    return save_figure(fig, path)


def write_gait_sweep(rows: Sequence[dict[str, Any]], out: str | Path) -> list[Path]:
    """gait_sweep.csv, gait_sweep.md and gait_sweep.png in ``out``."""
    d = ensure_dir(out, "--out")
    paths = [write_csv(d / "gait_sweep.csv", rows, GAIT_SWEEP_COLUMNS)]
    table = markdown_table(
        ["plant", "step (m)", "s/step", "double support", "CoM (m)", "walked", "min SS margin (m)",
         "max flat-foot pitch (deg)", "scuffs"],
        [[r["plant"], f"{r['step_length']:.2f}", f"{r['step_time']:g}", f"{100 * r['double_support_fraction']:.1f}%",
          f"{r['com_height']:g}",
          f"{r['steps_walked']}/{r['steps']}" if r["reachable"] else "out of reach",
          f"{r['min_margin_single']:.4f}" if r["reachable"] else "",
          f"{r['max_flat_foot_pitch_deg']:.2f}" if r["reachable"] else "", str(r["scuffs"])] for r in rows])
    paths.append(atomic_write_text(d / "gait_sweep.md", "# Preview walk over a gait grid (noise-free)\n\n"
                                   + table + "\n"))
    paths.append(gait_sweep_figure(rows, d / "gait_sweep.png"))
    return paths
