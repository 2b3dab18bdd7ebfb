"""The text report of ``t2biped bench floor`` (:mod:`t2biped.loop.floor`)."""

from __future__ import annotations

import statistics
from typing import Any

__all__ = ["format_report"]


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.2f} us"


def _verdict(ratio: float, target: float, ratios: list[float] | None = None) -> str:
    spread = f" (rounds {min(ratios):.2f}x to {max(ratios):.2f}x)" if ratios else ""
    return (f"{ratio:.2f}x its ABA floor{spread} (median of the rounds' ratios; target <= {target:g}x: "
            f"{'met' if ratio <= target else 'MISSED'})")


def _in_pass(part: dict[str, Any]) -> list[str]:
    values = part.get("in_pass") or []
    if not values:
        return []
    return [f"  in-pass: CPU time over the time spent inside ABA in the same pass {statistics.median(values):.2f}x "
            f"(rounds {min(values):.2f}x to {max(values):.2f}x; evaluations priced as they ran, cold caches included)"]


def _counted(b: dict[str, Any]) -> int:
    """The independent counters' sum: the process objects', one believed ZMP per run-sample
    where the plant step batches it (else its single ``pin.aba`` calls), the rest."""
    believed = b["run_samples"] if b["sources"].get("believed ZMP") else 0
    return b["process_n_aba"] + b["plant_n_aba"] + believed + b["single"] + b["derivatives"]


def format_report(result: dict[str, Any]) -> str:
    """The benchmark's dict as lines of text: counts by source, prices, ratios against the targets."""
    b, p, c = result["batch"], result["prices"], result["config"]
    per = max(1, b["run_samples"])
    lines = [
        "ABA floor of the loop (CPU time, time.process_time, one BLAS thread, one process; "
        f"{result['rounds']} interleaved rounds, each priced on either side of it; times and prices: medians)",
        *([f"machine: {result['machine']}"] if "machine" in result else []),
        "",
        f"one lockstep batch: {c['controller']} + {c['estimator']}, preset {c['preset']}, "
        f"{c['reading']} reading, B = {b['n_runs']} runs, {b['run_samples']} run-samples",
        f"  {'source':<16} {'ABA evaluations':>16} {'per run-sample':>15}",
    ]
    for name in ("filter", "look-ahead", "plant", "believed ZMP", "single pin.aba", "other"):
        n = b["sources"].get(name, 0)
        if n or name in ("filter", "look-ahead", "plant"):
            lines.append(f"  {name:<16} {n:>16,} {n / per:>15.1f}")
    lines += [
        f"  {'total':<16} {b['total']:>16,} {b['total'] / per:>15.1f}",
        f"  counters: filter + look-ahead process {b['process_n_aba']:,}, plant process {b['plant_n_aba']:,}, "
        f"believed ZMP one per run-sample {b['run_samples']:,}, single calls {b['single']:,} "
        f"(sum {_counted(b):,})",
        "",
        "price of one ABA evaluation on this machine (per state):",
        "  " + ", ".join(f"abaInParallel x{size}: {_us(v)}" for size, v in sorted(p["parallel"].items())
                         if size in b["sizes"]),
        f"  pin.aba single: {_us(p['single'])}; pin.computeABADerivatives: {_us(p['derivatives'])}",
        "",
        f"  loop {b['loop_s'] * 1e3:.1f} ms CPU ({b['loop_s'] / b['n_runs'] * 1e3:.2f} ms per run), "
        f"ABA floor {b['floor_s'] * 1e3:.1f} ms: {_verdict(b['ratio'], result['targets']['run'], b.get('ratios'))}",
        *_in_pass(b),
    ]
    g = result.get("grid")
    if g:
        lines += [
            "",
            f"Table 3 grid: {g['n_specs']} specs ({g['seeds']} seeds, 3 readings, 2 noise levels), "
            f"{g['n_run']} simulated after deduplication, serial run_grid; medians of {result['grid_rounds']} rounds",
            f"  ABA evaluations {g['total']:,} ({len(g['sizes'])} batch sizes, {g['single']:,} single, "
            f"{g['derivatives']:,} derivative calls)",
            f"  grid {g['loop_s']:.2f} s CPU, ABA floor {g['floor_s']:.2f} s: "
            f"{_verdict(g['ratio'], result['targets']['grid'], g.get('ratios'))}",
            *_in_pass(g),
        ]
    return "\n".join(lines)
