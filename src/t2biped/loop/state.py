"""What the lockstep loop carries from stage to stage: the batch's arrays and each run's own state.

A batch is B runs in lockstep (the first axis of every array). A run that
falls or fails leaves ``active``; the stages then work on the others only.
``idx`` is the active runs' indices as the last stage that may change them
left it (:meth:`BatchState.refresh`), so that every stage of a sample
reads the same runs as the stage before it unless it says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SimulationError

__all__ = ["RunState", "BatchState"]


@dataclass
class RunState:
    """One run's state besides the batched arrays."""

    seed: int
    error: SimulationError | None = None
    pid: Any = None
    n_samples: int = 0
    physical_fall: bool = False
    tip_stop: bool = False
    fall_time: float = -1.0
    fall_cause: str = ""
    """Why the run fell physically, in words, where the plant says ("" otherwise)."""
    energy_lost: list = field(default_factory=list)
    qd_jump: list = field(default_factory=list)
    landing: list = field(default_factory=list)
    pull_impulse: list = field(default_factory=list)
    """Per touch-down on a plant that models the impact: the normal impulses it would have
    pulled with (landing, old stance; N s), zeros where it pushed."""


@dataclass
class BatchState:
    """The batch between stages: records, beliefs, torques, the active mask.

    Arrays are (B, ...) unless noted; ``rec`` holds the (B, N, ...) rows of
    the run records (:mod:`t2biped.loop.recorder`).
    """

    runs: list[RunState]
    rec: dict[str, np.ndarray]
    lean: np.ndarray
    """(B, N) trunk lean reference (rad)."""
    trunk_target: np.ndarray
    """(B, N) trunk-centroid target x (m)."""
    flc_inputs: np.ndarray
    """(B, N, 2) the fuzzy controller's inputs (hip x, swing-ankle x; m)."""
    x_prior: np.ndarray
    """(B, 12) the estimator's a priori x^-(k|k-1) (the measurement without one)."""
    tau_prev: np.ndarray
    """(B, 6) the torque held over the previous sample (N m)."""
    stance_x: np.ndarray
    """(B,) world x of the current stance ankle (m)."""
    active: np.ndarray
    """(B,) bool: runs still going."""
    idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    # Per sample, written by one stage and read by the next:
    X: np.ndarray | None = None
    """(B, 12) true state x(k) at the start of the sample."""
    Y: np.ndarray | None = None
    """(B, 12) measurement y(k)."""
    belief: np.ndarray | None = None
    """(B, 12) the estimate x^(k|k) (y(k) without an estimator)."""
    source: np.ndarray | None = None
    """(B, 12) what the trunk controller reads: the look-ahead x^-(k+1) or y(k)."""
    target_sample: int = 0
    """The sample the trunk target is for (k + 1 with a look-ahead, else k)."""
    q_ref: np.ndarray | None = None
    """(B, 6) joint reference of sample k (rad)."""
    tau: np.ndarray | None = None
    """(B, 6) torque tau(k) (N m)."""

    @property
    def n_runs(self) -> int:
        return len(self.runs)

    def refresh(self) -> np.ndarray:
        """Recompute ``idx`` from ``active`` and return it."""
        self.idx = np.flatnonzero(self.active)
        return self.idx

    def fail(self, b: int, message: str) -> None:
        """Run b failed numerically (a diverged estimator or plant): it stops here."""
        self.runs[b].error = SimulationError(message)
        self.active[b] = False
