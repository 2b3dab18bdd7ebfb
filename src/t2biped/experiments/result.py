"""What every grid experiment returns (table3, filters, sweep, walk)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .runs import GridResult

__all__ = ["ExperimentResult"]


@dataclass
class ExperimentResult:
    """An experiment's aggregated rows, the grid of runs they came from, its Markdown report and
    the files it wrote. Experiments that have more to say derive from it (``FiltersResult``:
    the Figure 3 run; ``SweepResult``: the break points)."""

    rows: list[dict[str, Any]]
    """One row per aggregated cell (the CSV's rows)."""
    grid: GridResult
    """Every run's result (``grid.interrupted`` when a signal stopped it)."""
    markdown: str
    """The report (``*.md``)."""
    files: list[Path] = field(default_factory=list)
    """What it wrote, in order."""
    note: str = ""
    """A note on the grid for the command line (the walk: the preset taken for a missing one)."""
