"""The Monte Carlo runner: same numbers on every backend, per-run failures,
estimator timing that does not touch the numbers, the replay oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from t2biped import sim
from t2biped.errors import SimulationError
from t2biped.experiments.runner import Backend, RunSpec, run_grid, run_spec, summary_from_record
from t2biped.experiments.stats import mean_ci

distributed = pytest.importorskip("distributed")


def _grid() -> list[RunSpec]:
    """A small grid with and without estimator, with and without noise."""
    specs = []
    for label, controller, estimator in (("ctc", "ctc", "none"), ("t2flc+srukf@paper", "t2flc", "srukf")):
        for noise in (0.0, 1e-3):
            cfg = {"controller": controller, "estimator": estimator, "preset": "paper",
                   "process_noise": noise, "measurement_noise": noise}
            specs += [RunSpec(cfg, seed, group=label) for seed in range(3)]
    # A run that raises inside the worker (invalid configuration): kept as a failure.
    specs.insert(5, RunSpec({"controller": "ctc", "estimator": "none", "kp": -1.0}, 9, group="bad-kp"))
    return specs


def _outcome(grid):
    return [(r.spec.group, r.seed, r.summary, r.error_type, r.error) for r in grid.results]


@pytest.fixture(scope="module")
def dask_cluster():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                       scheduler_kwargs={"dashboard": False})
    try:
        yield cluster
    finally:
        cluster.close()


@pytest.fixture(scope="module")
def serial_grid():
    return run_grid(_grid(), Backend(jobs=1), progress=False)


def test_serial_summaries_are_those_of_simulate(serial_grid):
    for r in serial_grid.results:
        if r.ok:
            record = sim.simulate(sim.SimConfig.from_dict(dict(r.spec.config)), r.seed)
            assert r.summary == summary_from_record(record)
            assert r.summary["mzsm"] == record.meta["mzsm"]
            assert r.summary["frac_outside"] == record.meta["samples_outside"] / record.n_samples


def test_two_processes_give_identical_summaries(serial_grid):
    parallel = run_grid(_grid(), Backend(jobs=2, chunk_size=2), progress=False)
    assert parallel.n_workers == 2
    assert _outcome(parallel) == _outcome(serial_grid)


def test_dask_local_cluster_gives_identical_summaries(serial_grid, dask_cluster):
    grid = run_grid(_grid(), Backend(scheduler=dask_cluster.scheduler_address, chunk_size=3),
                    progress=False)
    assert grid.backend.startswith("dask")
    assert _outcome(grid) == _outcome(serial_grid)


def test_failed_run_is_reported_with_config_and_seed_others_complete(serial_grid):
    failed = serial_grid.failures
    assert [(r.group, r.seed) for r in failed] == [("bad-kp", 9)]
    r = failed[0]
    assert r.error_type == "ParameterError" and "kp" in r.error and not r.fell
    assert "bad-kp" in r.describe_failure() and "seed 9" in r.describe_failure()
    assert serial_grid.n_ok == len(serial_grid.results) - 1
    report = serial_grid.failure_report()
    assert "bad-kp: 1 of 1 failed" in report and "seed 9" in report


def test_a_fall_is_a_per_run_failure(monkeypatch):
    real = sim.simulate

    def falls_for_seed_1(config, seed, **kwargs):
        if seed == 1:
            raise SimulationError("sample 7: the robot has fallen")
        return real(config, seed, **kwargs)

    monkeypatch.setattr(sim, "simulate", falls_for_seed_1)
    specs = [RunSpec({"controller": "ctc", "estimator": "none", "process_noise": 1e-3,
                      "measurement_noise": 1e-3}, s, group="ctc") for s in range(3)]
    grid = run_grid(specs, Backend(jobs=1), progress=False)
    assert [r.ok for r in grid.results] == [True, False, True]
    bad = grid.results[1]
    assert bad.fell and bad.error_type == "SimulationError" and "fallen" in bad.error
    assert "ctc" in bad.describe_failure() and "seed 1" in bad.describe_failure()


def test_estimator_timer_measures_without_changing_numbers():
    config = sim.SimConfig(controller="t2flc", estimator="srukf")
    original = sim.make_estimator
    result = run_spec(RunSpec(config.to_dict(), 4, group="x"))
    assert sim.make_estimator is original  # a wrapper passed in, no module patched
    assert result.ok
    t = result.timing
    assert t["n_update"] == 41 and t["n_predict"] == 40
    assert 0 < t["estimator_s"] < t["total_s"]
    assert math.isclose(t["estimator_s"], t["predict_s"] + t["update_s"])
    assert result.summary == summary_from_record(sim.simulate(config, 4))
    # No estimator: no estimator time.
    plain = run_spec(RunSpec({"controller": "ctc", "estimator": "none"}, 0))
    assert "estimator_s" not in plain.timing and plain.timing["total_s"] > 0


def test_replay_of_the_driving_estimator_reproduces_the_record():
    from t2biped.experiments.replay import replay_estimator

    config = sim.SimConfig(controller="t2flc", estimator="srukf")
    record = sim.simulate(config, 3)
    x_est, x_prior, timing, _ = replay_estimator(record, config, "srukf")
    np.testing.assert_array_equal(x_est, record["x_est"])
    np.testing.assert_array_equal(x_prior, record["x_prior"])
    assert timing["estimator_s"] > 0
    # A replayed run's summary: the driver's margins, the replayed estimator's MSE.
    def replayed(estimator):
        r = run_spec(RunSpec(config.to_dict(), 3, group=estimator, kind="replay",
                             options={"replay_estimator": estimator}))
        assert r.ok and r.summary["mzsm"] == record.meta["mzsm"]
        assert r.summary["driver_mse"] == record.meta["mse"]
        return r.summary["mse"]

    # UKF and SRUKF are algebraically one filter; the EKF is another.
    assert replayed("ukf") == pytest.approx(record.meta["mse"], rel=1e-6)
    assert abs(replayed("ekf") / record.meta["mse"] - 1) > 1e-6


def test_mean_ci_against_hand_values():
    # t(0.975, 1) = 12.7062047..., t(0.975, 4) = 2.7764451...
    ci = mean_ci([1.0, 3.0])
    assert ci.mean == 2.0 and ci.std == pytest.approx(math.sqrt(2))
    assert ci.half_width == pytest.approx(12.7062047 * math.sqrt(2) / math.sqrt(2), rel=1e-7)
    ci = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    assert (ci.low, ci.high) == pytest.approx((3 - 2.7764451 * math.sqrt(2.5 / 5),
                                               3 + 2.7764451 * math.sqrt(2.5 / 5)), rel=1e-7)
    assert mean_ci([0.5] * 4).half_width == 0.0
    one = mean_ci([0.25])
    assert one.mean == 0.25 and math.isnan(one.low) and math.isnan(one.high)
    assert math.isnan(mean_ci([]).mean)



@pytest.mark.parametrize("level", [0.8, 0.9, 0.95, 0.99])
def test_intervals_equal_scipy_stats_quantiles(level):
    # the quantiles come from scipy.special; scipy.stats' t and normal must give the same numbers
    from scipy.stats import norm, t

    from t2biped.experiments.stats import rate_ci

    for n in (2, 3, 10, 101):
        x = [float(v) for v in range(n)]
        mean, std = float(np.mean(x)), float(np.std(x, ddof=1))
        half = float(t.ppf(0.5 + level / 2, n - 1)) * std / math.sqrt(n)
        ci = mean_ci(x, level)
        assert (ci.low, ci.high) == (mean - half, mean + half)  # the same operations: equal
    z = float(norm.ppf(0.5 + level / 2))
    for k, n in ((0, 20), (7, 20), (20, 20)):
        centre = (k + z * z / 2) / (n + z * z)
        half = z * math.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
        ci = rate_ci(k, n, level)
        assert (ci.low, ci.high) == (max(0.0, centre - half), min(1.0, centre + half))

@pytest.mark.parametrize("kwargs, message", [
    ({"jobs": 0}, "--jobs"),
    ({"dask_local": 0}, "--dask-local"),
    ({"scheduler": "tcp://127.0.0.1:1", "dask_local": 2}, "not both"),
    ({"jobs": 2, "scheduler": "tcp://127.0.0.1:1"}, "--jobs"),
    ({"scheduler": "  "}, "--scheduler"),
])
def test_backend_rejects_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Backend(**kwargs)


def test_backend_defaults_to_all_cores():
    import os

    b = Backend()
    assert b.n_jobs == (os.cpu_count() or 1)
    assert Backend(jobs=1).kind == "serial" and Backend(dask_local=2).kind == "dask"


def test_dask_local_option_starts_and_closes_its_own_cluster(serial_grid):
    specs = _grid()[:4]
    grid = run_grid(specs, Backend(dask_local=1), progress=False)
    assert grid.backend == "dask LocalCluster, 1 worker processes"
    assert _outcome(grid) == _outcome(serial_grid)[:4]


def test_a_failed_save_keeps_the_run(tmp_path):
    """--save-runs into a place that cannot be written: the summary survives,
    the reason is kept, and the other runs still save."""
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where a folder should be")
    cfg = {"controller": "ctc", "estimator": "none", "process_noise": 0.0, "measurement_noise": 0.0}
    bad = run_spec(RunSpec(cfg, 0, group="ctc", options={"save_dir": str(blocker / "runs")}))
    assert bad.ok and bad.summary is not None and bad.saved is None
    assert bad.save_error and "Error" in bad.save_error
    good = run_spec(RunSpec(cfg, 0, group="ctc", options={"save_dir": str(tmp_path / "new" / "runs")}))
    assert good.saved and good.save_error is None and good.summary == bad.summary
