"""Writing result files: atomically (write a temporary file, then rename),
a set of files as a unit (:func:`output_set`),
CSV with round-trip float precision, Markdown tables, number formatting."""

from __future__ import annotations

import csv
import io
import math
import os
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

from ..records.safe_files import Staged, atomic_write, check_output_dir, commit, discard, stage

__all__ = ["output_set", "atomic_write_bytes", "atomic_write_text", "write_csv", "markdown_table",
           "fmt", "fmt_ci", "ensure_dir", "save_figure"]


def ensure_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Create the output folder (and parents); refuse an empty path and a
    path that exists and is not a directory (the message names ``what``)."""
    p = check_output_dir(path, what)
    p.mkdir(parents=True, exist_ok=True)
    return p


# The output set being collected by :func:`output_set` in this context
# (thread, task), or None: writes go straight to their files.
_PENDING: ContextVar[list[Staged] | None] = ContextVar("t2biped_output_set", default=None)


@contextmanager
def output_set() -> Iterator[list[Path]]:
    """Replace every file written inside the block as one unit.

    Inside ``with output_set():`` the writers of this module
    (:func:`atomic_write_bytes`, :func:`atomic_write_text`, :func:`write_csv`,
    :func:`save_figure`) only *stage* their file: it is written in full to a
    temporary file next to its target and checked. When the block ends
    normally, every staged file is renamed onto its target; if any write (or
    anything else in the block) fails, every temporary file is removed, no
    target changes, and the error -- an ``OSError`` naming the file whose
    write failed -- propagates. The yielded list receives the targets after
    the commit.

    Nested blocks join the outermost one. Writers return their target path
    at once, as outside a block (the file appears at commit). Other threads
    are not affected (the set lives in a :class:`contextvars.ContextVar`).

    Renames within one folder do not fail short of a crash, but a set is not
    one atomic operation: a crash between two renames leaves some files new.
    """
    if _PENDING.get() is not None:  # nested: the outer block commits
        yield []
        return
    pending: list[Staged] = []
    token = _PENDING.set(pending)
    committed: list[Path] = []
    try:
        yield committed
    except BaseException:
        discard(pending)
        raise
    finally:
        _PENDING.reset(token)
    committed.extend(commit(pending))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename, so a
    crash mid-write leaves the old file or the new one, never half of one
    (:func:`t2biped.records.safe_files.atomic_write`: refuses a directory or a
    non-regular target such as ``/dev/null`` or a FIFO; an error names
    ``path``). Inside :func:`output_set` the file is only staged."""
    pending = _PENDING.get()
    if pending is None:
        return atomic_write(path, data)
    target = Path(os.fspath(path))
    for item in pending:
        if item.target == target:  # written twice in one set: the last write wins
            discard([item])
            pending.remove(item)
            break
    staged = stage(path, data)
    pending.append(staged)
    return staged.target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return value


def write_csv(path: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]],
              columns: Sequence[str]) -> Path:
    """CSV with a header; floats as ``repr`` (exact round trip), NaN/None empty."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_value(row.get(c)) for c in columns])
    return atomic_write_text(path, buf.getvalue())


def fmt(value: Any, spec: str = ".4f") -> str:
    """A number for a Markdown cell; '' for None, 'n/a' for NaN."""
    if value is None:
        return ""
    if isinstance(value, float) and math.isnan(value):
        return "n/a"
    return format(value, spec)


def fmt_ci(mean: float, low: float, high: float, spec: str = ".4f") -> str:
    """'0.0123 [0.0101, 0.0145]' (mean and interval), 'n/a' without data."""
    if isinstance(mean, float) and math.isnan(mean):
        return "n/a"
    if isinstance(low, float) and math.isnan(low):
        return fmt(mean, spec)
    return f"{fmt(mean, spec)} [{fmt(low, spec)}, {fmt(high, spec)}]"


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[str]],
                   align: Sequence[str] | None = None) -> str:
    """A GitHub-flavoured Markdown table; ``align`` items 'l' or 'r'."""
    align = align or ["l"] + ["r"] * (len(headers) - 1)
    rule = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(rule) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |")
    return "\n".join(lines)


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 150) -> Path:
    """Save a matplotlib figure as PNG atomically (rendered in memory first)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return atomic_write_bytes(path, buf.getvalue())
