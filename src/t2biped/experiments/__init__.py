"""Monte Carlo experiments: the paper's Table 3 and Figures 3-4, noise sweeps.

=======================  ======================================================
:mod:`.runner`           grid of (configuration, noise, seed) runs on joblib or Dask
:mod:`.table3`           ``t2biped table3``: MZSM of every controller configuration
:mod:`.filters`          ``t2biped filters``: MSE and cost of EKF, UKF, SRUKF, PF
:mod:`.sweep`            ``t2biped sweep``: MZSM against the noise variance
:mod:`.plots`            Figures 3 and 4 and the sweep plot (matplotlib, PNG)
:mod:`.bench`            ``t2biped bench runner``: throughput against worker count
:mod:`.cli`              ``add_parsers(subparsers)`` for the three subcommands
=======================  ======================================================

Submodules are imported on first use, so ``import t2biped.experiments`` is
cheap (workers of a process pool import only what a run needs).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "RunSpec": "runner", "RunResult": "runner", "GridResult": "runner", "Backend": "runner",
    "run_grid": "runner", "run_table3": "table3", "run_filters": "filters", "run_sweep": "sweep",
    "run_scaling_benchmark": "bench", "mean_ci": "stats", "parse_config": "configs",
    "ConfigSpec": "configs", "add_parsers": "cli",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
