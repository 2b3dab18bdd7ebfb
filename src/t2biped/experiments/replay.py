"""Replay an estimator on the measurements and torques of a recorded run.

In the paper's loop the estimator under test also drives the robot, so two
estimators are never compared on the same data, and one that misleads the
controller makes the robot fall and leaves no error to measure (our
particle filter with 200 particles does this at the paper's noise). The
replay mode of ``t2biped filters`` (``--driver ESTIMATOR``) separates the
two: the loop is driven by one estimator, and every estimator under test is
run afterwards on that run's measurements y(k) and torques tau(k), in the
order ``simulate`` uses (update with y(k), then predict with tau(k)), from
the same initial state, covariances and (for the particle filter) the same
seed stream as ``simulate`` would give it. Replaying the driving estimator
itself reproduces the record's estimates exactly (a test checks it).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from .. import sim
from ..dynamics.process import BipedProcess
from ..loop.registry import estimator_kind
from ..records.run_files import RunRecord
from ..robot.model import stance_model
from ..sim import SimConfig, simulate
from .summary import summary_from_record

__all__ = ["replay_estimator", "run_replay"]


def replay_estimator(record: Any, config: Any,
                     estimator: str) -> tuple[np.ndarray, np.ndarray, dict[str, float], int]:
    """Run ``estimator`` on ``record``'s y and tau with ``config``'s models.

    Returns ``(x_est, x_prior, timing, recoveries)``: the a posteriori
    estimates (N x 12), the a priori estimates (N x 12, row 0 = the initial
    state), the time spent in the estimator's predict and update calls
    (seconds) and the estimator's ``n_recoveries`` count (as simulate
    records it).
    """

    target = replace(config, estimator=estimator)
    filter_kwargs = {} if target.filter_substeps is None else {"substeps": target.filter_substeps}
    process = BipedProcess(stance_model(target.biped), dt=target.gait.dt, **filter_kwargs)
    _, filter_seq = np.random.SeedSequence(int(record.seed)).spawn(2)
    x0 = np.array(record["x_true"][0], dtype=float)
    batch = sim.make_batch_estimator(target, process, x0.copy(), 1)
    # the SRUKF, UKF and EKF run as in simulate: the batched filter, here with one run
    est = _OneRun(batch) if batch is not None else sim.make_estimator(target, process, x0.copy(), filter_seq)
    if est is None:
        raise ValueError("replay needs an estimator, got 'none'")
    y, tau = record["y_meas"], record["tau"]
    n = y.shape[0]
    x_est = np.zeros((n, 12))
    x_prior = np.zeros((n, 12))
    x_prior[0] = x0
    t_update = t_predict = 0.0
    for k in range(n):
        t0 = time.perf_counter()
        est.update(y[k])
        t_update += time.perf_counter() - t0
        x_est[k] = np.asarray(est.x, dtype=float)
        if k + 1 == n:
            break
        t0 = time.perf_counter()
        est.predict(tau[k])
        t_predict += time.perf_counter() - t0
        x_prior[k + 1] = np.asarray(est.x_prior, dtype=float)
    timing = {"estimator_s": t_update + t_predict, "predict_s": t_predict, "update_s": t_update,
              "n_predict": float(n - 1), "n_update": float(n)}
    return x_est, x_prior, timing, int(getattr(est, "n_recoveries", 0) or 0)


class _OneRun:
    """A batched estimator of one run seen as a single-run one."""

    def __init__(self, batch: Any) -> None:
        self.batch = batch

    def update(self, y: np.ndarray) -> None:
        self.batch.update(np.asarray(y, dtype=float)[None])

    def predict(self, u: np.ndarray) -> None:
        self.batch.predict(np.asarray(u, dtype=float)[None])

    @property
    def x(self) -> np.ndarray:
        return self.batch.x[0]

    @property
    def x_prior(self) -> np.ndarray:
        return self.batch.x_prior[0]

    @property
    def n_recoveries(self) -> int:
        return int(self.batch.n_recoveries[0])


def run_replay(spec: Any) -> tuple[dict[str, Any], dict[str, float], Any]:
    """Task of kind ``"replay"``: simulate with the driver, replay the target.

    The summary is the driving run's (MZSM and margins are those of the
    driven robot) with ``mse``/``mse_per_joint`` of the replayed estimator;
    the returned record is the driving run with ``x_est``/``x_prior``
    replaced by the replayed estimator's, so that ``summarize`` on it gives
    the summary back.
    """

    target = spec.options.get("replay_estimator")
    config = SimConfig.from_dict(dict(spec.config))
    if not estimator_kind(config.estimator).filters:
        raise ValueError("the driving configuration of a replay needs an estimator")
    t0 = time.perf_counter()
    driven = simulate(config, spec.seed)
    x_est, x_prior, timing, recoveries = replay_estimator(driven, config, target)
    timing["total_s"] = time.perf_counter() - t0
    meta = dict(driven.meta, driver_estimator=config.estimator, replayed_estimator=target,
                driver_mse=driven.meta.get("mse"), estimator_recoveries=recoveries,
                driver_estimator_recoveries=driven.meta.get("estimator_recoveries", 0))
    record = RunRecord(dict(driven.arrays, x_est=x_est, x_prior=x_prior), driven.config,
                       driven.seed, meta)
    summary = summary_from_record(record)
    summary["driver_mse"] = float(driven.meta["mse"])
    return summary, timing, record
