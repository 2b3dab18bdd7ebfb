"""Number and colour formatting shared by the URDF and MJCF generators (one private module, no cycle)."""

from __future__ import annotations

_COLORS = {
    "trunk": (0.55, 0.55, 0.6, 1.0),
    "left": (0.2, 0.4, 0.8, 1.0),
    "right": (0.85, 0.45, 0.15, 1.0),
}


def _num(x: float) -> str:
    # Round away float noise (0.1 + 0.2) so the file is stable and readable.
    s = format(float(x) + 0.0, ".12g")
    return "0" if s == "-0" else s


def _vec(*xs: float) -> str:
    return " ".join(_num(x) for x in xs)
