"""Type-2 against type-1 at equal cost: the paper's central claim put to the test.

For each noise reading and each plant model error, a T1FLC and a T2FLC are
tuned (:func:`t2biped.tuning.run.tune`) with the same optimizer,
budget, training seeds, objective (tip rate first, then mean MZSM) and
template (``calibrated``); then every controller is evaluated on the same
**held-out** seeds (1000 ..): the two tuned ones, the paper's Table 2 preset
as a T2FLC and as its exact type-1 counterpart (the same sets at their mid
means, :class:`~t2biped.fuzzy.T1FLC`), and the calibrated preset as T1 and
T2. Per cell: tip rate with its Wilson 95% interval, mean MZSM with its 95%
t-interval.

Outputs (``--out DIR``): ``presets/{t1,t2}_{reading}_e{error}.toml`` (each
with its provenance; their ``.ckpt.json`` checkpoints make an interrupted
study resume), ``typecompare.csv``, ``typecompare.md`` and
``typecompare.png`` (margin and tip rate against model error, T1 against
T2, one column per reading).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..fuzzy import load_preset
from ..sim import SimConfig
from ..tuning.run import HOLDOUT_FIRST_SEED, held_out, held_out_named, tune
from .output import atomic_write_text, ensure_dir, fmt_ci, markdown_table, save_figure, write_csv
from .plots import _figure as new_figure

__all__ = ["run_type_comparison", "TypeComparison", "COLUMNS"]

COLUMNS = ["reading", "model_error", "controller", "type", "n", "tip_rate", "tip_ci_low", "tip_ci_high",
           "mzsm", "mzsm_ci_low", "mzsm_ci_high", "preset_file"]
#: The controllers of each cell, in table order: (name, type, preset source).
CONTROLLERS = (("tuned T2", "t2", "tuned"), ("tuned T1", "t1", "tuned"),
               ("paper T2", "t2", "paper"), ("paper T1 (exact counterpart)", "t1", "paper"),
               ("calibrated T2", "t2", "calibrated"), ("calibrated T1", "t1", "calibrated"))


@dataclass
class TypeComparison:
    rows: list[dict[str, Any]]
    markdown: str
    files: list[Path] = field(default_factory=list)


def run_type_comparison(out_dir: str | Path, *, readings: Sequence[str] = ("model", "state", "torque"),
                        model_errors: Sequence[float] = (0.0, 0.1, 0.2), budget: int = 240, popsize: int = 2,
                        train_seeds: int = 4, holdout: int = 50, seed: int = 0, estimator: str = "srukf",
                        noise: float = 1e-3, backend: Any = None, progress: bool | None = None,
                        log: Any = print) -> TypeComparison:
    """Tune and compare (module docstring); returns the rows and writes the files into ``out_dir``."""

    out = ensure_dir(out_dir)
    presets_dir = ensure_dir(out / "presets")
    hold = list(range(HOLDOUT_FIRST_SEED, HOLDOUT_FIRST_SEED + holdout))
    rows: list[dict[str, Any]] = []
    for reading in readings:
        for error in model_errors:
            base = SimConfig(controller="t2flc", estimator=estimator, preset="calibrated", process_noise=noise,
                             measurement_noise=noise, process_noise_on=reading, model_error=float(error))
            tuned_files = {}
            for kind in ("t2", "t1"):
                path = presets_dir / f"{kind}_{reading}_e{error:g}.toml"
                log(f"tuning {kind.upper()}FLC, w on {reading}, model error {error:g} -> {path}")
                tune(path, kind=kind, sim_config=dataclasses.replace(base, model_error=0.0),
                     train_seeds=range(train_seeds), holdout_seeds=hold[:1], budget=budget, popsize=popsize,
                     seed=seed, model_error=float(error), backend=backend, progress=progress)
                tuned_files[kind] = path
            for name, kind, source in CONTROLLERS:
                if source == "tuned":
                    stats = held_out(load_preset(tuned_files[kind]), kind, base, hold)
                    preset_file = str(tuned_files[kind].relative_to(out))
                else:
                    stats = held_out_named(source, kind, base, hold)
                    preset_file = source
                rows.append({"reading": reading, "model_error": float(error), "controller": name, "type": kind,
                             "n": stats["n"], "tip_rate": stats["tip_rate"], "tip_ci_low": stats["tip_ci"][0],
                             "tip_ci_high": stats["tip_ci"][1], "mzsm": stats["mzsm"],
                             "mzsm_ci_low": stats["mzsm_ci"][0], "mzsm_ci_high": stats["mzsm_ci"][1],
                             "preset_file": preset_file})
    md = _markdown(rows, budget, train_seeds, holdout, estimator, noise)
    result = TypeComparison(rows, md)
    result.files = [write_csv(out / "typecompare.csv", rows, COLUMNS), atomic_write_text(out / "typecompare.md", md),
                    _figure(rows, out / "typecompare.png")]
    return result


def _markdown(rows, budget, train_seeds, holdout, estimator, noise) -> str:
    headers = ["reading", "model error", "controller", "tipped [95% CI]", "MZSM (m) [95% CI]"]
    body = [[r["reading"], f"{r['model_error']:.0%}", r["controller"],
             f"{r['tip_rate']:.2f} [{r['tip_ci_low']:.2f}, {r['tip_ci_high']:.2f}]",
             fmt_ci(r["mzsm"], r["mzsm_ci_low"], r["mzsm_ci_high"])] for r in rows]
    return "\n".join([
        "# Type-2 against type-1 at equal cost", "",
        f"T1FLC and T2FLC tuned from the calibrated preset by differential evolution with the same budget "
        f"({budget} closed-loop evaluations), training seeds (0-{train_seeds - 1}) and objective (tip rate, "
        f"then mean MZSM); {estimator.upper()} in the loop, w, v ~ N(0, {noise:g}). Every row on the same "
        f"{holdout} held-out seeds (1000-{1000 + holdout - 1}), never the training ones.", "",
        markdown_table(headers, body, ["l", "r", "l", "r", "r"]), "",
        "- tipped: runs whose true ZMP left the sole (or that failed), Wilson 95% interval; MZSM: mean "
        "over the runs, 95% t-interval.",
        "- paper T1: Table 2's sets at their mid means, the exact type-1 counterpart of the paper's T2FLC.",
    ]) + "\n"


def _figure(rows: Sequence[dict[str, Any]], path: Path) -> Path:

    readings = list(dict.fromkeys(r["reading"] for r in rows))
    fig = new_figure(4.0 * len(readings), 6.0)
    axes = fig.subplots(2, len(readings), squeeze=False, sharex=True)
    styles = {"tuned T2": ("#d62728", "-o"), "tuned T1": ("#1f77b4", "-s"), "paper T2": ("#d62728", ":^"),
              "paper T1 (exact counterpart)": ("#1f77b4", ":v")}
    for j, reading in enumerate(readings):
        for name, (color, style) in styles.items():
            mine = sorted((r for r in rows if r["reading"] == reading and r["controller"] == name),
                          key=lambda r: r["model_error"])
            if not mine:
                continue
            e = np.array([100 * r["model_error"] for r in mine])
            m = np.array([r["mzsm"] for r in mine])
            lo = np.array([r["mzsm_ci_low"] for r in mine])
            hi = np.array([r["mzsm_ci_high"] for r in mine])
            yerr = np.maximum(0.0, np.nan_to_num([m - lo, hi - m]))  # no interval (n = 1): no bar
            axes[0, j].errorbar(e, m, yerr=yerr, fmt=style,
                                color=color, ms=4, capsize=2, label=name)
            t = np.array([r["tip_rate"] for r in mine])
            axes[1, j].plot(e, t, style, color=color, ms=4, label=name)
        axes[0, j].set_title(f"w on {reading}", fontsize=9)
        axes[1, j].set_xlabel("plant model error (%)")
        axes[1, j].set_ylim(-0.03, 1.03)
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("held-out MZSM (m)")
    axes[1, 0].set_ylabel("held-out tip rate")
    axes[0, 0].legend(fontsize=6)
    fig.tight_layout()
    return save_figure(fig, path)
