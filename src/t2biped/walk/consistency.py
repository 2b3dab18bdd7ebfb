r"""The walk's filter process noise chosen from the runs' own consistency (``--filter-q auto``).

The walk's filters (:mod:`t2biped.walk.sensing`) model every channel as a
double integrator driven by the commanded acceleration, with an unmodelled
acceleration of std sigma_a (``WalkSensing.filter_accel_std``). On a plant
that is not the filter's model no sigma_a is right by construction, so it
is picked by consistency (DESIGN.md, "Where the noise enters"): the
normalized innovation squared r^T S^-1 r of a consistent filter is
chi^2 of the measurement dimension (14 here), and it needs no truth.

:func:`choose_accel_std` runs an ``evaluate(sigma_a)`` (one NIS array per
training run) over a grid of sigma_a and takes the grid point whose mean NIS
over all samples of the training runs is nearest to the dimension (in log
ratio: the NIS falls as sigma_a grows). It records, for every grid point,
the mean NIS and the share of samples whose NIS averaged over the training
runs lies in the Monte Carlo band chi^2(14 R)/R (Bar-Shalom, Li and
Kirubarajan, ch. 5). :func:`auto_walk_sensing` does it on the walk itself
(training seeds :data:`AUTO_TRAIN_SEEDS`, kept apart from the evaluation
seeds 0, 1, ...), and returns the :class:`~t2biped.walk.sensing.WalkSensing`
with the chosen sigma_a (one for every phase) and the record of the choice.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ParameterError
from ..figures.drawing import _figure, _save_png
from ..gaits.preview import PreviewGaitParams
from ..loop.registry import estimator_kind
from .loop import (
    format_choice,  # noqa: F401  (printed with the walk)
    walk_preview,
)
from .sensing import N_CHANNELS, JointKF, WalkSensing, WalkSensors, nees_band

__all__ = ["DEFAULT_GRID", "AUTO_TRAIN_SEEDS", "choose_accel_std", "auto_walk_sensing", "format_choice", "plot_consistency", "walk_runs", "format_runs", "consistency_series"]

#: sigma_a tried by ``--filter-q auto`` (rad/s^2): about sqrt(2) apart.
DEFAULT_GRID = (0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.0, 16.0, 22.0, 32.0)
#: Training seeds of ``--filter-q auto`` (apart from the evaluation seeds 0, 1, ...).
AUTO_TRAIN_SEEDS = (1000, 1001, 1002, 1003, 1004)


def _stats(runs: Sequence[np.ndarray], dim: int) -> dict[str, float]:
    runs = [np.asarray(r, float) for r in runs]
    allv = np.concatenate(runs)
    n_up = min(len(r) for r in runs)
    mc = np.mean([r[:n_up] for r in runs], axis=0)
    lo, hi = nees_band(dim, len(runs))
    return {"mean": float(np.mean(allv)), "mc_in_band": float(np.mean((mc >= lo) & (mc <= hi))) if n_up else 0.0}


def choose_accel_std(evaluate: Callable[[float], Any], grid: Sequence[float] = DEFAULT_GRID,
                     dim: int = 2 * N_CHANNELS, criterion: str = "nis") -> dict[str, Any]:
    """The sigma_a of ``grid`` whose mean NIS over the training runs is nearest ``dim`` (log ratio).

    ``criterion='nees'`` uses the NEES instead (it needs the truth: a simulation's choice, not a
    robot's).

    ``evaluate(sigma_a)`` returns the training runs' NIS arrays (a list, one per run; they may differ
    in length), or a dict with them under ``'nis'`` and, optionally, ``'nees'`` (the same shape) and
    ``'walked'`` (steps walked per run), which are recorded too. Deterministic: the same evaluate
    gives the same choice (ties go to the smaller sigma_a). Returns ``{'accel_std', 'nis_mean',
    'nis_mc_in_band', 'nis_mc_band', 'dim', 'table'}``, ``table`` one dict per grid point."""
    if criterion not in ("nis", "nees"):
        raise ParameterError(f"criterion must be 'nis' or 'nees', got {criterion!r}")
    grid = [float(s) for s in grid]
    if not grid or any(not (math.isfinite(s) and s > 0) for s in grid) or sorted(grid) != grid:
        raise ParameterError(f"the sigma_a grid must be increasing finite numbers > 0, got {grid!r}")
    table = []
    for s in grid:
        got = evaluate(s)
        got = got if isinstance(got, dict) else {"nis": got}
        st = _stats(got["nis"], dim)
        row = {"accel_std": s, "nis_mean": st["mean"], "nis_mc_in_band": st["mc_in_band"]}
        if "nees" in got:
            ne = _stats(got["nees"], dim)
            row.update(nees_mean=ne["mean"], nees_mc_in_band=ne["mc_in_band"],
                       nees_in_band=float(np.mean(np.concatenate(
                           [(np.asarray(e) >= nees_band(dim)[0]) & (np.asarray(e) <= nees_band(dim)[1])
                            for e in got["nees"]]))))
        if "walked" in got:
            row["walked"] = [int(w) for w in got["walked"]]
        table.append(row)
    key = f"{criterion}_mean"
    gap = [abs(math.log(r[key] / dim)) if r[key] > 0 else math.inf for r in table]
    best = table[int(np.argmin(gap))]
    out = {"accel_std": best["accel_std"], "criterion": criterion, "nis_mean": best["nis_mean"],
           "nis_mc_in_band": best["nis_mc_in_band"], "dim": dim, "grid": grid, "table": table}
    for k in ("nees_mean", "nees_in_band", "nees_mc_in_band"):
        if k in best:
            out[k] = best[k]
    return out


def auto_walk_sensing(gait=None, plant: str = "mujoco", estimator: str = "joint-kf",
                      measurement_noise: float = 1e-3, sensing: WalkSensing | None = None,
                      train_seeds: Sequence[int] | None = None, grid: Sequence[float] | None = None,
                      params=None, criterion: str | None = None) -> tuple[WalkSensing, dict[str, Any]]:
    """``--filter-q auto`` on the walk: walk ``train_seeds`` with each sigma_a of ``grid`` on every
    channel, choose, return (``sensing`` with the choice, the choice's record). None:
    :data:`AUTO_TRAIN_SEEDS`, :data:`DEFAULT_GRID`, :data:`DEFAULT_CRITERION`.

    ``criterion`` 'nis' / 'nees': one sigma_a for every channel and phase, the grid point whose mean
    14-dimensional NIS / NEES is nearest 14 (:func:`choose_accel_std`). 'channel-nees' /
    'channel-nis': one sigma_a per channel and hold class (single support or standing; double
    support and the hold into an exchange), the grid point whose mean 2-dimensional NEES / NIS of
    that channel over those samples is nearest 2 (:func:`choose_channel_accel_std`,
    :func:`channel_consistency`); the chosen vector is walked once more on the training seeds and
    its consistency recorded. The NEES rules use the true state: a simulation's choice, not one a
    robot could make; the NIS ones need no truth (but the NIS is not consistent with the NEES on the
    walk: docs/walking.md "Under noise")."""

    criterion = DEFAULT_CRITERION if criterion is None else criterion
    if criterion not in CRITERIA:
        raise ParameterError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if not estimator_kind(estimator).filters:
        raise ParameterError("--filter-q auto needs a filter (an estimator other than 'none')")
    g = PreviewGaitParams() if gait is None else gait
    base = replace(WalkSensing() if sensing is None else sensing, filter_q=None)
    seeds = [int(s) for s in (AUTO_TRAIN_SEEDS if train_seeds is None else train_seeds)]
    grid = DEFAULT_GRID if grid is None else grid
    R = WalkSensors(float(measurement_noise), base, np.random.default_rng(0)).R
    per_channel: list[dict[str, Any]] = []

    def walk(sn: WalkSensing) -> list:
        return [walk_preview(g, plant, params, measurement_noise=measurement_noise, sensing=sn,
                             estimator=estimator, seed=k) for k in seeds]

    def evaluate(s: float) -> dict[str, Any]:
        sn = replace(base, filter_accel_std=s, filter_accel_std_double=None, channel_accel_std=None,
                     channel_accel_std_double=None)
        rs = walk(sn)
        if criterion.startswith("channel"):
            per_channel.append({"accel_std": s, **_class_means(rs, sn, R)})
        return {"nis": [r.arrays["nis"] for r in rs], "nees": [r.arrays["nees"] for r in rs],
                "walked": [r.summary["steps_walked"] for r in rs]}

    choice = choose_accel_std(evaluate, grid, criterion="nis" if criterion.startswith("channel") else criterion)
    choice.update(criterion=criterion, train_seeds=seeds, plant=plant, estimator=estimator, steps=int(g.steps),
                  measurement_noise=float(measurement_noise),
                  nis_mc_band=list(nees_band(2 * N_CHANNELS, len(seeds))))
    if not criterion.startswith("channel"):
        return replace(base, filter_accel_std=choice["accel_std"], filter_accel_std_double=None,
                       channel_accel_std=None, channel_accel_std_double=None), choice
    picked = choose_channel_accel_std(per_channel, criterion.split("-")[1])
    out = replace(base, channel_accel_std=tuple(picked["single"]), channel_accel_std_double=tuple(picked["double"]))
    rs = walk(out)
    nees_all, nis_all = (np.concatenate([r.arrays[k] for r in rs]) for k in ("nees", "nis"))
    lo, hi = nees_band(2 * N_CHANNELS)
    choice.update(channel_accel_std=picked["single"], channel_accel_std_double=picked["double"],
                  channel_table=[{k: (list(map(float, v)) if k != "accel_std" else v) for k, v in _flat(row).items()}
                                 for row in per_channel],
                  nees_mean=float(np.mean(nees_all)), nis_mean=float(np.mean(nis_all)),
                  nees_in_band=float(np.mean((nees_all >= lo) & (nees_all <= hi))),
                  nis_in_band=float(np.mean((nis_all >= lo) & (nis_all <= hi))),
                  nis_mc_in_band=_stats([r.arrays["nis"] for r in rs], 2 * N_CHANNELS)["mc_in_band"],
                  walked_chosen=[int(r.summary["steps_walked"]) for r in rs])
    choice.pop("accel_std")
    return out, choice


def _class_means(results: Sequence[Any], sensing: WalkSensing, R: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Mean per-channel 2-dimensional NEES and NIS over the samples of each hold class of ``results``."""
    ne, ni, dbl = [], [], []
    for r in results:
        e, i = channel_consistency(r, sensing, R)
        ne.append(e), ni.append(i), dbl.append(hold_is_double(r.plan, len(e)))
    ne, ni, dbl = np.concatenate(ne), np.concatenate(ni), np.concatenate(dbl)
    return {cls: {"nees": ne[m].mean(0), "nis": ni[m].mean(0)} for cls, m in (("single", ~dbl), ("double", dbl))}


def _flat(row: dict[str, Any]) -> dict[str, Any]:
    return {"accel_std": row["accel_std"], **{f"{k}_{cls}": row[cls][k] for cls in ("single", "double")
                                                for k in ("nees", "nis")}}


#: ``--filter-q auto``'s default rule: sigma_a per channel and hold class by the NEES (the truth).
DEFAULT_CRITERION = "channel-nees"
CRITERIA = ("channel-nees", "channel-nis", "nees", "nis")


def hold_is_double(plan, n: int) -> np.ndarray:
    """(n,) whether sample k's prediction ran over a double-support hold (or the hold into an
    exchange): the holds that take ``WalkSensing.accel_std(True)``; False at sample 0."""
    return np.array([False] + [bool(plan.phase[k - 1] == "double" or plan.exchange[k]) for k in range(1, n)])


def channel_consistency(result, sensing: WalkSensing, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(NEES, NIS), each (N, 7): per sample and channel, the 2-dimensional NEES of the posterior
    (angle and rate error) and NIS of the update's innovation, of a sensed walk ``result``. The
    covariances are replayed with :class:`~t2biped.walk.sensing.JointKF` on the walk's schedule of
    holds and exchanges: a linear filter's P does not depend on the data, so they are the covariances
    of the joint-kf, the SRUKF, UKF and EKF (to rounding); for a particle filter, the Kalman filter's."""

    a, plan = result.arrays, result.plan
    n, m = len(a["nees"]), N_CHANNELS
    kf = JointKF(R, np.zeros(2 * m), sensing.initial_std ** 2 * np.eye(2 * m), float(plan.t[1] - plan.t[0]),
                 sensing.accel_std(False), sensing.filter_q)
    e, r = a["chan_true"] - a["chan_est"], a["chan_meas"] - a["chan_prior"]
    dbl = hold_is_double(plan, n)
    ne, ni = np.empty((n, m)), np.empty((n, m))
    blocks = [np.array([c, c + m]) for c in range(m)]
    for k in range(n):
        if k > 0:
            kf.predict(np.zeros(m), sensing.accel_std(bool(dbl[k])))
        if plan.exchange[k]:
            kf.relabel()
        S = kf.P + R
        kf.update(np.zeros(2 * m))
        for c, ix in enumerate(blocks):
            ni[k, c] = r[k, ix] @ np.linalg.solve(S[np.ix_(ix, ix)], r[k, ix])
            ne[k, c] = e[k, ix] @ np.linalg.solve(kf.P[np.ix_(ix, ix)], e[k, ix])
    return ne, ni


def choose_channel_accel_std(table: Sequence[dict[str, Any]], key: str = "nees") -> dict[str, Any]:
    """Per channel and hold class, the sigma_a of ``table`` whose mean 2-dimensional ``key`` ('nees' or
    'nis') over the training samples is nearest 2 (log ratio; ties to the smaller sigma_a). ``table``:
    one dict per grid point, ``{'accel_std': s, 'single': {'nees': (7,), 'nis': (7,)}, 'double': ...}``
    (the means over the samples of that hold class with every channel at s; :func:`auto_walk_sensing`).
    Returns ``{'single': [7 sigma_a], 'double': [7 sigma_a]}``."""
    out = {}
    for cls in ("single", "double"):
        M = np.array([row[cls][key] for row in table])        # (grid, 7)
        gap = np.where(M > 0, np.abs(np.log(np.where(M > 0, M, 1.0) / 2.0)), np.inf)
        out[cls] = [float(table[i]["accel_std"]) for i in np.argmin(gap, axis=0)]
    return out


def consistency_series(results: Sequence[Any], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, mean over the runs of ``arrays[key]``) over the samples every run reached."""
    n_up = min(len(r.arrays[key]) for r in results)
    return (np.asarray(results[0].arrays["t"][:n_up], float),
            np.mean([np.asarray(r.arrays[key][:n_up], float) for r in results], axis=0))


def plot_consistency(results: Sequence[Any], path, *, title: str = "") -> Any:
    """NEES (top) and NIS (bottom) over time, the mean over the runs ``results`` (sensed
    :class:`~t2biped.walk.loop.WalkResult` of one configuration, one per seed), against the
    Monte Carlo 95 % band chi^2(14 R)/R (shaded) and the single-run band chi^2_14 (dotted); the
    plan's double support in grey. Writes a PNG to ``path`` and returns its path."""


    if not results or any("nis" not in r.arrays for r in results):
        raise ParameterError("plot_consistency needs sensed walks (measurement noise and an estimator)")
    R, dim = len(results), 2 * N_CHANNELS
    lo, hi = nees_band(dim, R)
    lo1, hi1 = nees_band(dim)
    fig = _figure(9.0, 5.5)
    axes = fig.subplots(2, 1, sharex=True)
    plan = results[0].plan
    for ax, key, name in zip(axes, ("nees", "nis"), ("NEES", "NIS")):
        t, m = consistency_series(results, key)
        dbl = np.asarray(plan.phase[:len(t)]) == "double"
        ax.fill_between(t, 0, 1, where=dbl, color="0.88", transform=ax.get_xaxis_transform(), step="post",
                        label="double support")
        ax.axhspan(lo, hi, color="tab:green", alpha=0.25, label=f"95 % band, mean of {R} runs [{lo:.1f}, {hi:.1f}]")
        for y in (lo1, hi1):
            ax.axhline(y, color="tab:green", ls=":", lw=1)
        ax.axhline(dim, color="k", lw=0.8)
        ax.plot(t, m, color="tab:blue", lw=1, label=f"{name}, mean over {R} seeds")
        inside = float(np.mean((m >= lo) & (m <= hi)))
        ax.set_ylabel(f"{name} (dim {dim})")
        ax.set_yscale("log")
        ax.set_title(f"{name}: {100 * inside:.0f} % of samples in the band, mean {np.mean(m):.2f}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save_png(fig, Path(path))


def walk_runs(steps: int = 10, seeds: int = 20, plant: str = "mujoco", estimator: str = "joint-kf",
              sensing: WalkSensing | None = None, measurement_noise: float = 1e-3, first_seed: int = 0,
              filter_q: float | None = None) -> list:
    """The walks of seeds ``first_seed ..``; ``filter_q`` a variance: the filters' Q is that
    variance times the identity on the 14 channels, angles and rates (:attr:`WalkSensing.filter_q`,
    the paper's Q = 1e-3 read per channel, outside the sigma_a family) instead of the sigma_a model."""

    g = PreviewGaitParams(steps=steps)
    sn = WalkSensing() if sensing is None else sensing
    if filter_q is not None:
        sn = replace(sn, filter_q=float(filter_q))
    return [walk_preview(g, plant, measurement_noise=measurement_noise, sensing=sn, estimator=estimator, seed=s)
            for s in range(first_seed, first_seed + seeds)]


def format_runs(results: Sequence[Any]) -> str:
    """One line: steps walked, margin, NEES and NIS (mean, share of samples in the single-run band,
    share of samples whose mean over the runs is in the Monte Carlo band)."""
    S = [r.summary for r in results]
    lo, hi = nees_band(2 * N_CHANNELS, len(results))
    parts = []
    for key in ("nees", "nis"):
        _, m = consistency_series(results, key)
        allv = np.concatenate([r.arrays[key] for r in results])
        parts.append(f"{key.upper()} mean {np.mean(allv):.2f}, in band {np.mean([s[key + '_in_band'] for s in S]):.3f}, "
                     f"MC in band {np.mean((m >= lo) & (m <= hi)):.3f}")
    steps = S[0]["steps_planned"]
    ok = sum(s["steps_walked"] == steps for s in S)
    mm = np.array([s["min_margin_single"] for s in S], float)
    return (f"walked {ok}/{len(S)} ({steps} steps), steps walked min {min(s['steps_walked'] for s in S)}, "
            f"min SS margin {np.nanmin(mm) if np.isfinite(mm).any() else math.nan:.4f} m; " + "; ".join(parts))


if __name__ == "__main__":  # pragma: no cover
    # python -m t2biped.walk.consistency STEPS SEEDS PLANT (SIGMA_A | q=VAR | auto[-CRITERION]) [ESTIMATOR] [FIGURE.png]
    import sys

    a = sys.argv[1:]
    steps, seeds, plant, how = int(a[0]), int(a[1]), a[2], a[3]
    est = a[4] if len(a) > 4 else "joint-kf"
    if how.startswith("q="):
        rs = walk_runs(steps, seeds, plant, est, filter_q=float(how[2:]))
    elif how.startswith("auto"):
        from ..gaits.preview import PreviewGaitParams
        sn, choice = auto_walk_sensing(PreviewGaitParams(steps=steps), plant, est,
                                       criterion=how[5:] or None)
        print(format_choice(choice))
        rs = walk_runs(steps, seeds, plant, est, sensing=sn)
    else:
        rs = walk_runs(steps, seeds, plant, est, sensing=WalkSensing(filter_accel_std=float(how)))
    print(f"{plant}, {est}, {how}, seeds 0-{seeds - 1}: {format_runs(rs)}")
    if len(a) > 5:
        print("wrote", plot_consistency(rs, a[5], title=f"preview walk, {plant}, {est}, {how}"))
