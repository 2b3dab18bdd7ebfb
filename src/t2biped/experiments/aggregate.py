"""Statistics of a group of runs (one configuration at one noise level).

Every statistic is over the group's *completed* runs (a run that falls is
completed: its record ends at the fall, and it counts in the MZSM over all
runs, as in the paper); runs that failed (a numerical divergence,
``n_diverged``, or another error) are counted in ``n_failed`` and otherwise
left out. ``n_tipped``: runs whose true ZMP left the sole at some sample
(a tipping foot); ``n_fell``: runs that fell (on the rigid plant tipped or
pulled off the ground, on a contact plant the plant's fall criterion),
each with a Wilson 95% interval of its rate.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Hashable, Iterable, Sequence

from .runner import RunResult
from .stats import mean_ci, rate_ci

__all__ = ["group_results", "group_stats", "STAT_COLUMNS", "N_JOINTS"]

N_JOINTS = 6
#: Columns :func:`group_stats` fills, in the CSV's order.
STAT_COLUMNS = (
    ["n_runs", "n_ok", "n_failed", "n_diverged", "n_tipped", "tip_rate", "tip_ci_low", "tip_ci_high",
     "n_fell", "fall_rate", "fall_ci_low", "fall_ci_high", "n_physical_fall", "deduplicated"]
    + [f"{m}_{s}" for m in ("mzsm", "frac_outside", "min_margin", "mse", "min_swing_clearance")
       for s in ("mean", "ci_low", "ci_high", "std")]
    + [f"mse_joint{j + 1}" for j in range(N_JOINTS)]
    + ["time_run_mean_s", "time_estimator_mean_s", "time_estimator_ci_low_s",
       "time_estimator_ci_high_s", "time_estimator_per_sample_s"]
)


def group_results(results: Iterable[RunResult],
                  key: Callable[[RunResult], Hashable]) -> dict[Hashable, list[RunResult]]:
    """Results by ``key(result)``, in order of first appearance."""
    out: dict[Hashable, list[RunResult]] = {}
    for r in results:
        out.setdefault(key(r), []).append(r)
    return out


def _put(row: dict[str, Any], name: str, values: Sequence[float]) -> None:
    ci = mean_ci(values)
    row[f"{name}_mean"], row[f"{name}_ci_low"], row[f"{name}_ci_high"] = ci.mean, ci.low, ci.high
    row[f"{name}_std"] = ci.std


def group_stats(results: Sequence[RunResult]) -> dict[str, Any]:
    """Counts, mean/95% CI of MZSM, fraction of samples outside the sole,
    minimum margin and MSE, the per-joint MSE of the paper's formula
    ((1/Nr) sum_r of each run's mean over samples of e^2), and timings."""
    ok = [r for r in results if r.ok]
    row: dict[str, Any] = {
        "n_runs": len(results), "n_ok": len(ok), "n_failed": len(results) - len(ok),
        "n_diverged": sum(1 for r in results if not r.ok and r.fell),
        "n_physical_fall": sum(1 for r in ok if r.summary.get("physical_fall")),
        "deduplicated": any(r.deduplicated for r in results),
    }
    for name, key in (("tip", "tipped"), ("fall", "fell")):
        ci = rate_ci(sum(1 for r in ok if r.summary.get(key)), len(ok))
        row[f"n_{'tipped' if name == 'tip' else 'fell'}"] = ci.k
        row[f"{name}_rate"], row[f"{name}_ci_low"], row[f"{name}_ci_high"] = ci.rate, ci.low, ci.high
    for name in ("mzsm", "frac_outside", "min_margin", "mse", "min_swing_clearance"):
        _put(row, name, [r.summary[name] for r in ok])
    for j in range(N_JOINTS):
        vals = [r.summary["mse_per_joint"][j] for r in ok]
        row[f"mse_joint{j + 1}"] = math.fsum(vals) / len(vals) if vals else math.nan
    row["time_run_mean_s"] = _mean([r.timing.get("total_s") for r in ok])
    est = [r.timing["estimator_s"] for r in ok if "estimator_s" in r.timing]
    ci = mean_ci(est)
    row["time_estimator_mean_s"] = ci.mean
    row["time_estimator_ci_low_s"], row["time_estimator_ci_high_s"] = ci.low, ci.high
    per_sample = [r.timing["estimator_s"] / r.summary["n_samples"] for r in ok if "estimator_s" in r.timing]
    row["time_estimator_per_sample_s"] = _mean(per_sample)
    row["first_error"] = next((r.describe_failure() for r in results if not r.ok), "")
    row["seeds"] = _seed_range([r.seed for r in results])
    return row


def _mean(values: Iterable[float | None]) -> float:
    vals = [float(v) for v in values if v is not None]
    return math.fsum(vals) / len(vals) if vals else math.nan


def _seed_range(seeds: Sequence[int]) -> str:
    if not seeds:
        return ""
    s = sorted(set(seeds))
    if s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}" if len(s) > 1 else str(s[0])
    return " ".join(map(str, s))
