"""One lockstep batch over runs that differ in their noise (:func:`t2biped.loop.lockstep.simulate_runs`).

The truth is the run alone: ``simulate(configs[b], seeds[b])``. Every per-run quantity
(the draws, the reading, the filter's Q and R) is the run's own and every batched part
computes a run apart from the others, so the records must be equal array by array, not
merely close. The batched filters' per-run Q and R are checked the same way, with runs
dropping out of the batch (the gathered path).
"""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.dynamics.process import BipedProcess
from t2biped.errors import ParameterError, ShapeError
from t2biped.estimation.batch import BatchEKF, BatchSRUKF, BatchUKF, jacobian_per_run
from t2biped.loop.build import _eye_jacobians, _identity
from t2biped.loop.lockstep import shared_config, simulate_runs
from t2biped.sim import SimConfig, simulate_many


def _mixed(controller: str, estimator: str) -> tuple[list[SimConfig], list[int]]:
    configs, seeds = [], []
    for noise in (0.0, 1e-3):
        for reading in ("model", "state", "torque"):
            for seed in (0, 3):
                configs.append(SimConfig(controller=controller, estimator=estimator, process_noise=noise,
                                         measurement_noise=noise, process_noise_on=reading, n_particles=40))
                seeds.append(seed)
    return configs, seeds


def _assert_same_record(alone, batched) -> None:
    assert alone.config == batched.config and alone.seed == batched.seed
    assert alone.names == batched.names
    for name in alone.names:
        assert np.array_equal(np.asarray(alone[name]), np.asarray(batched[name]), equal_nan=True), name
    assert alone.meta == batched.meta


@pytest.mark.parametrize("controller,estimator", [("t2flc", "srukf"), ("pid", "none"), ("t1flc", "pf")])
def test_a_mixed_batch_gives_each_run_its_record_alone(controller, estimator):
    configs, seeds = _mixed(controller, estimator)
    batched = simulate_runs(configs, seeds, errors="return")
    assert len(batched) == len(configs)
    for config, seed, record in zip(configs, seeds, batched):
        alone = simulate_many(config, [seed], errors="return")[0]
        if isinstance(alone, Exception):  # a diverged run fails alike, at the same sample
            assert type(record) is type(alone) and str(record) == str(alone)
        else:
            _assert_same_record(alone, record)


def test_runs_may_differ_in_their_noise_only():
    base = SimConfig()
    assert shared_config([base, SimConfig(process_noise=0.0, process_noise_on="torque")]) is base
    with pytest.raises(ParameterError, match="run 1 differs from run 0 in controller"):
        simulate_runs([base, SimConfig(controller="pid", estimator="none")], [0, 1])
    with pytest.raises(ParameterError, match="one configuration per seed"):
        simulate_runs([base], [0, 1])


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.standard_normal((n, n)) * scale
    return A @ A.T + scale**2 * np.eye(n)


@pytest.mark.parametrize("cls", [BatchSRUKF, BatchUKF, BatchEKF])
def test_batched_filters_with_per_run_noise_equal_each_run_alone(cls):
    process = BipedProcess()
    rng = np.random.default_rng(7)
    x0 = np.concatenate([np.full(6, 0.1), np.zeros(6)])
    Q = [_spd(rng, 12, s) for s in (1e-3, 1e-2, 1e-4)]
    R = [_spd(rng, 12, s) for s in (1e-3, 3e-3, 1e-2)]
    extra = {} if cls is not BatchEKF else {"F_jac": jacobian_per_run(process.state_jacobian),
                                            "H_jac": _eye_jacobians}
    batch = cls(process, _identity, np.stack(Q), np.stack(R), x0, np.eye(12) * 1e-6, n_runs=3, **extra)
    alone = [cls(process, _identity, Q[b], R[b], x0, np.eye(12) * 1e-6, n_runs=1, **extra) for b in range(3)]
    Y = x0 + 1e-3 * rng.standard_normal((4, 3, 12))
    tau = np.zeros(6)
    for k in range(4):
        if k == 2:
            batch.active = np.array([True, False, True])  # run 1 stops: the gathered path
        live = np.flatnonzero(batch.active)
        batch.update(Y[k])
        batch.predict(tau)
        for b in live:
            alone[b].update(Y[k, b:b + 1])
            alone[b].predict(tau)
    for b in range(3):
        assert np.array_equal(batch.x[b], alone[b].x[0])
        assert np.array_equal(batch.P[b], alone[b].P[0])
    assert batch.Q.shape == (3, 12, 12) and np.array_equal(batch.Q[1], 0.5 * (Q[1] + Q[1].T))


def test_per_run_noise_is_checked_run_by_run():
    process = BipedProcess()
    x0 = np.zeros(12)
    Q = np.stack([np.eye(12), np.eye(12)])
    Q[1, 0, 0] = np.nan
    with pytest.raises(ParameterError, match=r"Q\[1\] contains NaN"):
        BatchSRUKF(process, _identity, Q, np.eye(12), x0, np.eye(12), n_runs=2)
    with pytest.raises(ShapeError, match=r"per-run R must have shape \(2, d, d\)"):
        BatchSRUKF(process, _identity, np.eye(12), np.stack([np.eye(12)] * 3), x0, np.eye(12), n_runs=2)
