"""The closed loop of Figure 2 as stages over a batch of runs.

* :mod:`~t2biped.loop.registry`: the one table of plant, estimator and controller names;
* :mod:`~t2biped.loop.state`: what the stages pass on (the batch's arrays, each run's state);
* :mod:`~t2biped.loop.estimators`: one estimator interface, batched or per run;
* :mod:`~t2biped.loop.stages`: measure, estimate, look ahead, trunk target, joint reference,
  joint control, plant step; predict, disturb, exchange, check;
* :mod:`~t2biped.loop.recorder`: the record rows and the RunRecords;
* :mod:`~t2biped.loop.lockstep`: :func:`simulate_many` builds the stages once and runs them.

Importing this package is light (the registry only); the loop loads on first use.
"""

from __future__ import annotations

from typing import Any

__all__ = ["simulate", "simulate_many"]


def __getattr__(name: str) -> Any:
    # Lazy: the command line reads the registry without loading Pinocchio.
    if name in __all__:
        from . import lockstep

        return getattr(lockstep, name)
    raise AttributeError(f"module 't2biped.loop' has no attribute {name!r}")
