"""The table files of an experiment, made comparable across runs (their wall-clock parts removed)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

TABLES = ("table3.csv", "table3.md", "table3_runs.csv")


def strip_csv(text: str) -> list[list[str]]:
    """A CSV's rows without its ``time_*`` columns."""
    rows = list(csv.reader(io.StringIO(text)))
    keep = [i for i, name in enumerate(rows[0]) if not name.startswith("time_")]
    return [[row[i] for i in keep] for row in rows]


def comparable(folder: Path, tables: tuple[str, ...] = TABLES) -> dict[str, object]:
    """The table files without their wall-clock parts."""
    out: dict[str, object] = {}
    for name in tables:
        text = (folder / name).read_text()
        out[name] = (strip_csv(text) if name.endswith(".csv")
                     else [line for line in text.splitlines() if not line.startswith("- Run on ")])
    return out
