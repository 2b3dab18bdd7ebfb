"""Writing result files: atomically (write a temporary file, then rename),
CSV with round-trip float precision, Markdown tables, number formatting."""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from contextlib import suppress
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

__all__ = ["atomic_write_bytes", "atomic_write_text", "write_csv", "markdown_table",
           "fmt", "fmt_ci", "ensure_dir", "save_figure"]


def ensure_dir(path: str | os.PathLike[str]) -> Path:
    """Create the output folder (and parents); refuse a path that is a file."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"--out {p} exists and is not a directory")
    p.mkdir(parents=True, exist_ok=True)
    return p


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename, so a
    crash mid-write leaves the old file or the new one, never half of one."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        mask = os.umask(0o022)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, target)
    except BaseException:
        with suppress(OSError):
            os.unlink(tmp)
        raise
    return target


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
