"""The replay page's legend: what each colour of the scene means, and the run's timing (HTML)."""

from __future__ import annotations

import html
from typing import Sequence

from .record import ReplayRun
from .scene import (ESTIMATE_PALETTE, SUPPORT_COLOR, SUPPORT_OPACITY, TRUE_PALETTE, TRUNK_COM_COLOR,
                    TRUNK_REFERENCE_COLOR, ZMP_BELIEVED_COLOR, ZMP_TRUE_COLOR)

__all__ = ["legend_html"]


def _swatch(color: int, opacity: float = 1.0) -> str:
    return f'<span class="sw" style="background:#{color:06x};opacity:{opacity}"></span>'


def legend_html(runs: Sequence[ReplayRun], speed: float, offsets: Sequence[float] = ()) -> str:
    """The key of the standalone page (colours, runs, time base)."""
    rows = [
        f"{_swatch(TRUE_PALETTE.trunk)}true robot &nbsp; "
        f"{_swatch(ESTIMATE_PALETTE.trunk, 0.6)}estimated robot (wireframe)",
        f"{_swatch(ZMP_TRUE_COLOR)}true ZMP &nbsp; {_swatch(ZMP_BELIEVED_COLOR)}believed ZMP "
        "&nbsp; (pins over the stance sole, outlined in black)",
        f"{_swatch(TRUNK_COM_COLOR)}trunk centroid &nbsp; "
        f"{_swatch(TRUNK_REFERENCE_COLOR)}its fuzzy-controller reference",
    ]
    if any(run.support is not None for run in runs):
        rows.append(f"{_swatch(SUPPORT_COLOR, SUPPORT_OPACITY)}support polygon (the stance sole, or both "
                    "soles' hull in double support); both soles outlined in black")
    for i, run in enumerate(runs):
        where = f" (at y + {offsets[i]:g} m)" if len(runs) > 1 and i < len(offsets) else ""
        rows.append(f"<b>{html.escape(run.label)}</b>{where}: {run.n_samples} samples, "
                    f"dt = {run.dt:g} s, {run.duration:g} s at speed {speed:g}")
    rows.append("Open Controls &rarr; Animations for play / pause / time")
    return "<br>".join(rows)
