"""``t2biped bench release``: today's Table 3 grid against an earlier release's, in one run.

Both versions run the same command, ``t2biped table3 --seeds N --jobs 1``,
each in its own subprocess (the earlier one from its source tree, exported
with ``git archive`` from this checkout), alternating old and new and
flipping the order every round, with one BLAS thread. Both trees run from
copies in a temporary directory (today's is copied from the working tree),
byte-compiled there once before the rounds: a run reads its modules'
bytecode as an installed package does, and where the environment forbids
writing bytecode (``PYTHONDONTWRITEBYTECODE``) no round recompiles its
modules (today's 160 against the release's fewer). The measure is CPU
time (user + system of the child, ``resource.getrusage``) per run of the
grid, so a shared machine's load moves it much less than wall time, and a
version that runs more readings or seeds is compared per run. The result is
the median of the per-round ratios old / new, with its range.

It needs a git checkout that holds the earlier commit (a developer
benchmark); elsewhere it says so and stops.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import T2BipedError
from .machine import describe

__all__ = ["ReleaseBenchError", "ReleaseBench", "run_benchmark", "format_report", "compile_tree", "PREVIOUS_RELEASE"]

#: The release the speed issue measures against (the last before the lockstep loop landed).
PREVIOUS_RELEASE = "97c5fdc"

_RUNS = re.compile(r"table3: (\d+) runs")


class ReleaseBenchError(T2BipedError, RuntimeError):
    """The earlier release cannot be checked out or run (not a git checkout, unknown commit...)."""


@dataclass
class ReleaseBench:
    """Per-round CPU seconds per run of the grid, for the earlier release and today's code."""

    ref: str
    seeds: int
    old_per_run: list[float] = field(default_factory=list)
    new_per_run: list[float] = field(default_factory=list)
    old_runs: int = 0
    new_runs: int = 0
    machine: str = ""
    """:func:`t2biped.benchmarks.machine.describe` of the machine it ran on."""

    @property
    def ratios(self) -> list[float]:
        return [o / n for o, n in zip(self.old_per_run, self.new_per_run)]


def _checkout_root() -> Path:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError) as exc:
        raise ReleaseBenchError("bench release needs the git checkout t2biped runs from (git rev-parse failed: "
                                f"{exc})") from exc
    return Path(out.stdout.strip())


def export_release(ref: str, into: Path) -> Path:
    """The ``src`` tree of commit ``ref`` of this checkout, exported into ``into``; returns it."""
    root = _checkout_root()
    archive = subprocess.run(["git", "-C", str(root), "archive", "--format=tar", ref, "src"], capture_output=True,
                             timeout=120)
    if archive.returncode != 0:
        raise ReleaseBenchError(f"cannot export {ref!r} from {root}: {archive.stderr.decode(errors='replace').strip()}")
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True, timeout=120)
    return into / "src"


def compile_tree(src: Path) -> None:
    """Byte-compile the source tree ``src`` in place (its ``__pycache__`` directories)."""
    proc = subprocess.run([sys.executable, "-m", "compileall", "-q", str(src)], capture_output=True, text=True,
                          timeout=600)
    if proc.returncode != 0:
        raise ReleaseBenchError(f"cannot byte-compile {src}: {(proc.stdout + proc.stderr).strip()[-500:]}")


def _one(src: Path, seeds: int, out: Path) -> tuple[float, int]:
    """CPU seconds of one ``table3`` grid run from source tree ``src``, and its number of runs."""
    env = dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([sys.executable, "-m", "t2biped", "table3", "--seeds", str(seeds), "--jobs", "1",
                           "--no-progress", "--out", str(out)], capture_output=True, text=True, env=env,
                          timeout=3600)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise ReleaseBenchError(f"table3 from {src} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    match = _RUNS.search(proc.stdout)
    if not match:
        raise ReleaseBenchError(f"table3 from {src} did not say how many runs it made")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, int(match.group(1))


def run_benchmark(ref: str = PREVIOUS_RELEASE, seeds: int = 10, rounds: int = 3) -> ReleaseBench:
    """Interleaved rounds of the ``seeds``-seed Table 3 grid, release ``ref`` against today's code."""
    if seeds < 1 or rounds < 1:
        raise ValueError(f"seeds and rounds must be >= 1, got {seeds}, {rounds}")
    today = Path(__file__).resolve().parents[2]
    result = ReleaseBench(ref=ref, seeds=seeds, machine=describe())
    with tempfile.TemporaryDirectory(prefix="t2biped-release-") as tmp:
        old_src = export_release(ref, Path(tmp))
        today = shutil.copytree(today, Path(tmp) / "today" / "src",
                                ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        for src in (old_src, today):
            compile_tree(src)
        for r in range(rounds):
            order = (("old", old_src), ("new", today)) if r % 2 == 0 else (("new", today), ("old", old_src))
            for name, src in order:
                cpu, runs = _one(src, seeds, Path(tmp) / f"{name}{r}")
                getattr(result, f"{name}_per_run").append(cpu / runs)
                setattr(result, f"{name}_runs", runs)
    return result


def format_report(result: ReleaseBench) -> str:
    ratios = result.ratios
    old, new = statistics.median(result.old_per_run), statistics.median(result.new_per_run)
    return "\n".join([
        f"Table 3 grid, {result.seeds} seeds, serial, one BLAS thread; CPU time per run of the grid, "
        f"{len(ratios)} interleaved rounds",
        *([f"  machine: {result.machine}"] if result.machine else []),
        f"  release {result.ref}: {result.old_runs} runs, {1000 * old:.2f} ms CPU a run (median)",
        f"  today:           {result.new_runs} runs, {1000 * new:.2f} ms CPU a run (median)",
        f"  today is {statistics.median(ratios):.2f}x faster per run (median; range {min(ratios):.2f}x to "
        f"{max(ratios):.2f}x; target >= 8x: {'met' if statistics.median(ratios) >= 8 else 'MISSED'})",
    ])
