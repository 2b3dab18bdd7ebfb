"""argparse ``type=`` functions shared by every t2biped command line.

Light on purpose (standard library only): the parsers are built without
importing Pinocchio. Each raises ``argparse.ArgumentTypeError``, which
argparse turns into one usage line on stderr and exit status 2, naming the
option.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Callable

from .choices import PRESETS, is_preset_file

__all__ = ["int_at_least", "int_in_range", "float_in_range", "path_arg", "preset_arg"]


def int_in_range(minimum: int, maximum: int | None = None, why: str = "") -> Callable[[str], int]:
    """argparse type: an integer in [minimum, maximum] (no maximum when None).

    Accepts what ``int()`` accepts (``1000``, ``1_000``); ``1e3`` is refused
    as not an integer. ``why`` is appended to the range message.
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            want = (f"an integer >= {minimum}" if maximum is None
                    else f"an integer from {minimum} to {maximum}")
            raise argparse.ArgumentTypeError(f"must be {want}{why}, got {value}")
        return value

    parse.__name__ = "int"  # argparse's own messages say "invalid int value"
    return parse


def int_at_least(minimum: int, why: str = "") -> Callable[[str], int]:
    """argparse type: an integer >= ``minimum``."""
    return int_in_range(minimum, None, why)


def float_in_range(low: float, high: float, *, low_open: bool = False,
                   unit: str = "") -> Callable[[str], float]:
    """argparse type: a finite float in [low, high] (``(low, high]`` when
    ``low_open``); NaN, inf and out-of-range values are refused."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid float value: {text!r}") from None
        below = value <= low if low_open else value < low
        if not math.isfinite(value) or below or value > high:
            lo = "(" if low_open else "["
            raise argparse.ArgumentTypeError(
                f"must be a finite number in {lo}{low:g}, {high:g}]{unit}, got {text}")
        return value

    parse.__name__ = "float"
    return parse


def path_arg(text: str) -> Path:
    """argparse type: a non-empty path (``--out ""`` would mean the current
    folder, or a file with no name)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path: give a file or folder name")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"path {text!r} contains a NUL character")
    return Path(text)


path_arg.__name__ = "path"


def preset_arg(text: str) -> str:
    """argparse type: a built-in preset name or an existing .toml preset file."""
    if text in PRESETS:
        return text
    if is_preset_file(text):
        return str(Path(text).resolve())
    if text.endswith(".toml"):
        raise argparse.ArgumentTypeError(f"no preset file {text!r}")
    raise argparse.ArgumentTypeError(f"choose from {', '.join(PRESETS)} or give a PRESET.toml, got {text!r}")
