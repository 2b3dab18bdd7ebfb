"""Figures of the experiments, as PNG: Figure 3, Figure 4, the noise sweep, the walks' survival curves.

Drawn on ``matplotlib.figure.Figure`` with the Agg canvas directly (no
pyplot, no global backend switch), so they work headless, in workers and
next to a user's interactive session alike.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .configs import FIGURE3_JOINTS, PAPER_FIG4_MSE, PAPER_FIG4_NOTE, PAPER_FIG4_TIME
from .output import save_figure

# Imports inside functions are lazy on purpose: matplotlib loads only when a figure is drawn.

__all__ = ["figure3", "figure4", "sweep_figure", "placeholder_figure", "survival_figure", "SURVIVAL_OFFSET"]

_OURS = "#1f77b4"
_PAPER = "#bbbbbb"


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def placeholder_figure(path: str | Path, title: str, message: str) -> Path:
    """A figure that says why the real one could not be drawn."""
    fig = _figure(6, 3)
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.set_title(title)
    ax.text(0.5, 0.5, message, ha="center", va="center", wrap=True, transform=ax.transAxes)
    return save_figure(fig, path)


def figure3(record: Any, path: str | Path, *, estimator: str, title_extra: str = "") -> Path:
    """True vs estimated joint angles of one run, six panels, with y(k).

    The paper's Figure 3 shows the same six joints (stance ankle, knee, hip;
    swing hip, knee, ankle) for its SRUKF; it gives curves, no numbers, so
    each panel's title carries this run's mean squared error instead.
    """
    t = np.asarray(record["t"])
    x_true, x_est, y = (np.asarray(record[name])[:, :6] for name in ("x_true", "x_est", "y_meas"))
    fig = _figure(11, 6.5)
    axes = fig.subplots(2, 3, sharex=True)
    for j, ax in enumerate(axes.flat):
        ax.plot(t, y[:, j], ".", color="0.6", ms=3, label="measured y(k)")
        ax.plot(t, x_true[:, j], "-", color="k", lw=1.5, label="true x(k)")
        ax.plot(t, x_est[:, j], "--", color="#d62728", lw=1.5, label=f"{estimator.upper()} estimate")
        mse = float(np.mean((x_true[:, j] - x_est[:, j]) ** 2))
        ax.set_title(f"{FIGURE3_JOINTS[j]}  (MSE {mse:.2e} rad$^2$)", fontsize=9)
        ax.grid(alpha=0.3)
        if j % 3 == 0:
            ax.set_ylabel("joint angle (rad)")
        if j >= 3:
            ax.set_xlabel("t (s)")
    axes.flat[0].legend(fontsize=8, loc="best")
    fig.suptitle(f"Figure 3: true and {estimator.upper()}-estimated joint angles, seed "
                 f"{record.seed}{title_extra}", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)


def figure4(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """MSE and execution time per estimator, ours beside the paper's.

    Ours: mean over successful runs with the 95% interval as error bar; time
    = predict + update of the estimator per run (the quantity the paper's
    execution time most likely measures). Paper: Figure 4's values; its
    times are a range (0.05-0.09 s for EKF, UKF, SRUKF), drawn as a bar to
    the middle with the range as error bar; its PF MSE is only "about as low
    as the SRUKF's" (marked, not drawn).
    """
    names = [row["estimator"] for row in rows]
    x = np.arange(len(names))
    w = 0.38
    fig = _figure(11, 4.2)
    ax_mse, ax_time = fig.subplots(1, 2)

    def bars(ax, means, lows, highs, paper, paper_err, ylabel, title, log):
        means = np.asarray(means, dtype=float)
        err = np.vstack([means - np.asarray(lows, float), np.asarray(highs, float) - means])
        err = np.where(np.isfinite(err), np.maximum(err, 0.0), 0.0)
        if log:  # a t-interval reaching below 0 has no lower end on a log axis
            err[0] = np.where(err[0] >= means, 0.0, err[0])
        ok = np.isfinite(means)
        ax.bar(x[ok] - w / 2, means[ok], w, yerr=err[:, ok], capsize=3, color=_OURS, label="ours")
        for i in np.flatnonzero(~ok):
            ax.text(x[i] - w / 2, 0.03, "ours: no successful run", rotation=90, ha="center",
                    va="bottom", fontsize=7, transform=ax.get_xaxis_transform())
        p = np.array([np.nan if v is None else v for v in paper], dtype=float)
        has = np.isfinite(p)
        perr = None
        if paper_err is not None:
            perr = np.array(paper_err, dtype=float)[:, has]
        ax.bar(x[has] + w / 2, p[has], w, yerr=perr, capsize=3, color=_PAPER, hatch="//",
               edgecolor="0.4", label="paper")
        for i in np.flatnonzero(~has):
            said = PAPER_FIG4_NOTE.get(names[i]) if "MSE" in ylabel else None
            note = "paper: " + said.replace("about ", "about\n") if said else "paper:\nno value"
            ax.text(x[i] + w / 2, 0.03, note.replace("\n", " "), rotation=90, ha="center",
                    va="bottom", fontsize=7, transform=ax.get_xaxis_transform())
        ax.set_xticks(x, [f"{n.upper()}\n{row['n_ok']}/{row['n_runs']} ok" for n, row in zip(names, rows)])
        ax.set_xlim(-0.7, len(names) - 0.3)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        if log:
            ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)

    mse = [row["mse_mean"] for row in rows]
    finite = [v for v in mse if isinstance(v, float) and math.isfinite(v) and v > 0]
    bars(ax_mse, mse, [row["mse_ci_low"] for row in rows], [row["mse_ci_high"] for row in rows],
         [PAPER_FIG4_MSE.get(n) for n in names], None,
         "MSE (rad$^2$, mean over samples and joints)", "estimation error",
         log=bool(finite) and max(finite) / min(finite) > 30)
    paper_t = [PAPER_FIG4_TIME.get(n) for n in names]
    mid = [None if r is None else (r[0] + r[1]) / 2 for r in paper_t]
    perr = [[0.0 if r is None else (r[1] - r[0]) / 2 for r in paper_t]] * 2
    bars(ax_time, [row["time_estimator_mean_s"] for row in rows],
         [row["time_estimator_ci_low_s"] for row in rows], [row["time_estimator_ci_high_s"] for row in rows],
         mid, perr, "time per run (s)", "execution time (ours: predict + update; paper: MATLAB 7.0)",
         log=False)
    fig.suptitle("Figure 4: estimators over Monte Carlo runs", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)


def sweep_figure(rows: Sequence[dict[str, Any]], configs: Sequence[str], path: str | Path, *,
                 xlabel: str, paper_noise: float | None = 1e-3) -> Path:
    """MZSM (mean and 95% band) and fraction of fallen runs against variance."""
    fig = _figure(8, 7)
    ax, ax_fail = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    colors = [f"C{i}" for i in range(10)]
    markers = "os^vDP*Xh<>"
    for i, label in enumerate(configs):
        mine = sorted((r for r in rows if r["configuration"] == label), key=lambda r: r["variance"])
        v = np.array([r["variance"] for r in mine])
        m = np.array([r["mzsm_mean"] for r in mine], dtype=float)
        lo = np.array([r["mzsm_ci_low"] for r in mine], dtype=float)
        hi = np.array([r["mzsm_ci_high"] for r in mine], dtype=float)
        c = colors[i % len(colors)]
        mk = markers[i % len(markers)]
        ax.plot(v, m, "-", marker=mk, color=c, ms=5, label=label)
        band = np.isfinite(lo) & np.isfinite(hi)
        ax.fill_between(v[band], lo[band], hi[band], color=c, alpha=0.12, lw=0)
        fell = np.array([r["n_fell"] / r["n_runs"] if r["n_runs"] else np.nan for r in mine])
        ax_fail.plot(v, fell, "-", marker=mk, color=c, ms=5, label=label)
    ax.axhline(0.0, color="k", lw=1, ls=":")
    ax.text(0.01, 0.02, "MZSM < 0: on average the ZMP is outside the sole", transform=ax.transAxes,
            fontsize=8, color="0.3")
    for a in (ax, ax_fail):
        a.set_xscale("log")
        a.grid(alpha=0.3, which="both")
        if paper_noise is not None:
            a.axvline(paper_noise, color="0.5", lw=1, ls="--")
    if paper_noise is not None:
        ax.text(paper_noise, ax.get_ylim()[1], " paper's noise", va="top", fontsize=8, color="0.4")
    ax.set_ylabel("MZSM (m), true ZMP")
    ax.set_title("Mean ZMP stability margin against noise (mean, 95% CI over successful runs)",
                 fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax_fail.set_ylabel("fraction of runs\nthat fell")
    ax_fail.set_ylim(-0.05, 1.05)
    ax_fail.set_xlabel(xlabel)
    fig.tight_layout()
    return save_figure(fig, path)


#: Vertical spacing of coinciding survival curves (fraction of runs).
SURVIVAL_OFFSET = 0.008
_LINE_STYLES = ("-", "--", "-.", ":")


def survival_figure(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Fraction of runs still walking at the start of each step, a panel per (plant, reading).

    A row's ``survival`` is the curve (s = 0 .. steps); with ``survival_ci_low`` /
    ``survival_ci_high`` (the preview walk grid: Wilson 95 % intervals of each point) the
    band is shaded around it. Rows without runs (a skipped configuration) are not drawn.
    """
    from matplotlib.ticker import MaxNLocator

    rows = [r for r in rows if r.get("n_ok", 1)]
    panels = sorted({(r["plant"], r["reading"]) for r in rows})
    cols = math.ceil(math.sqrt(len(panels))) if panels else 1
    nrows = max(1, math.ceil(len(panels) / cols))
    fig = _figure(4.2 * cols, 3.2 * nrows)
    axes = np.atleast_1d(fig.subplots(nrows, cols, sharey=True, squeeze=False)).ravel()
    for ax, (plant, reading) in zip(axes, panels):
        mine = [r for r in rows if (r["plant"], r["reading"]) == (plant, reading)]
        _survival_panel(ax, mine)
        gaits = sorted({r["gait"] for r in mine if r.get("gait")})
        ax.set_title(f"{plant} plant, " + "".join(f"{g} gait, " for g in gaits) + f"w on {reading}", fontsize=9)
        ax.set_xlabel("steps completed (step 0 is the first)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(-0.08, 1.08)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("fraction of runs with >= that many steps")
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    if panels:
        axes[0].legend(fontsize=6, loc="upper right")
    fig.suptitle(f"Survival over {rows[0]['steps'] if rows else 0} steps (noise {rows[0]['noise'] if rows else 0:g})"
                 + (", Wilson 95 % bands" if any("survival_ci_low" in r for r in rows) else ""), fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _survival_panel(ax: Any, mine: Sequence[dict[str, Any]]) -> None:
    # Curves that coincide (often: every run ends in the same step) are drawn with their own
    # line style and a small vertical offset each, so that none hides another.
    coincide = len({tuple(np.round(r["survival"], 12)) for r in mine}) < len(mine)
    for j, r in enumerate(mine):
        s = np.arange(len(r["survival"]))
        offset = SURVIVAL_OFFSET * (j - (len(mine) - 1) / 2) if coincide else 0.0
        color = f"C{j % 10}"
        ax.step(s, np.asarray(r["survival"]) + offset, where="post", label=r["configuration"], lw=1.4,
                color=color, linestyle=_LINE_STYLES[(j // 10 + j) % len(_LINE_STYLES)])
        if "survival_ci_low" in r:
            ax.fill_between(s, r["survival_ci_low"], r["survival_ci_high"], step="post", color=color, alpha=0.12,
                            lw=0)
    if coincide:
        ax.text(0.98, 0.5, f"coinciding curves offset by {SURVIVAL_OFFSET:g} each", transform=ax.transAxes,
                fontsize=6, color="0.35", ha="right")
