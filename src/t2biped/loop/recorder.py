"""The run records of a batch: the (B, N, ...) rows the stages fill, and the RunRecords made from them."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..records.run_files import RunRecord
from ..records.metrics import run_metrics
from ..robot.zmp import margin
from .state import BatchState

__all__ = ["RECORD_ROWS", "allocate_rows", "finish_records"]

#: The per-sample rows every record holds, by name and width (() a scalar per sample).
RECORD_ROWS: tuple[tuple[str, Any], ...] = (
    ("x_true", 12), ("y_meas", 12), ("x_est", 12), ("x_prior", 12), ("x_ref", 12), ("qdd_ref", 6),
    ("tau", 6), ("a_true", 6), ("zmp_true", 2), ("zmp_believed", 2), ("x_lookahead", 12),
    ("cop", 2), ("ground_force", 3), ("foot_pose", 3), ("swing_clearance", ()), ("stance_ankle_x", ()))


def rows(B: int, n_samples: int, width: int | tuple[int, ...] = (), dtype: Any = float,
         fill: Any = 0.0) -> np.ndarray:
    shape = (B, n_samples) + ((width,) if isinstance(width, int) else tuple(width))
    return np.full(shape, fill, dtype=dtype)


def allocate_rows(B: int, n_samples: int, support: np.ndarray) -> dict[str, np.ndarray]:
    """Empty rows of a batch: zeros, the plan's support polygon ((N, 2), m) as each sample's
    support (a contact plant overwrites it with what it measures), every believed ZMP valid."""
    rec = {name: rows(B, n_samples, width) for name, width in RECORD_ROWS}
    rec["support"] = np.broadcast_to(np.asarray(support, dtype=float)[None], (B, n_samples, 2)).copy()
    rec["heel_contact"] = rows(B, n_samples, dtype=bool, fill=False)
    rec["toe_contact"] = rows(B, n_samples, dtype=bool, fill=False)
    rec["zmp_believed_valid"] = rows(B, n_samples, dtype=bool, fill=True)
    return rec


def finish_records(state: BatchState, *, plan: Any, configs: Any, bank: Any, support: np.ndarray,
                   exchanges: frozenset, w_state: np.ndarray, tau_dist: np.ndarray, tau_sigma: np.ndarray,
                   errors: str) -> list:
    """One RunRecord per run (its rows up to its last sample), or its SimulationError.

    ``configs``: each run's configuration; ``tau_sigma`` (B, 6): each run's torque-disturbance std.
    ``errors="raise"`` raises the first run's error instead. ``support`` (N, 2): the plan's
    support polygon per sample (m), against which the believed margin is taken; the meta's
    ``heel_x``/``toe_x`` are its first sample's (the stance sole of a single-support start).
    """
    heel, toe = float(support[0, 0]), float(support[0, 1])
    out: list = []
    n_samples = plan.t.shape[0]
    dicts: dict[int, dict] = {}  # once per configuration object: each RunRecord keeps its own JSON copy of it
    for b, run in enumerate(state.runs):
        config = configs[b]
        if id(config) not in dicts:
            dicts[id(config)] = config.to_dict()
        config_dict = dicts[id(config)]
        if run.error is not None:
            if errors == "raise":
                raise run.error
            out.append(run.error)
            continue
        n = run.n_samples
        arrays = {name: value[b, :n] for name, value in state.rec.items()}  # RunRecord copies them
        arrays.update(t=plan.t[:n],
                      margin=margin(arrays["zmp_true"][:, 0], arrays["support"][:, 0], arrays["support"][:, 1]),
                      margin_believed=margin(arrays["zmp_believed"][:, 0], support[:n, 0], support[:n, 1]),
                      trunk_target=state.trunk_target[b, :n], lean_ref=state.lean[b, :n],
                      flc_inputs=state.flc_inputs[b, :n], w_state=w_state[b, :n],
                      tau_disturbance=tau_dist[b, :n], foot_pitch=arrays["foot_pose"][:, 2],
                      step_index=plan.step_index[:n])
        meta = {"heel_x": float(heel), "toe_x": float(toe), "dt": config.gait.dt,
                "estimator_recoveries": bank.n_recoveries(b),
                "plant": config.plant, "process_noise_on": config.process_noise_on,
                "physical_fall": bool(run.physical_fall), "physical_fall_time": float(run.fall_time),
                **({"fall_cause": run.fall_cause} if run.fall_cause else {}),
                "stopped_at_tip": bool(run.tip_stop), "steps": int(config.gait.steps),
                "touchdown_samples": sorted(k for k in exchanges if k < n),
                "impact_energy_loss": run.energy_lost, "impact_velocity_jump": run.qd_jump,
                "touchdown_landing": run.landing,
                **({"touchdown_pull_impulse": run.pull_impulse} if run.pull_impulse else {}),
                "planned_samples": int(n_samples), "torque_noise_std": tau_sigma[b].tolist()}
        meta.update(run_metrics(arrays, heel, toe, meta))
        out.append(RunRecord(arrays=arrays, config=config_dict, seed=run.seed, meta=meta))
    return out
