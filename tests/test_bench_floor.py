"""``t2biped bench floor`` runs, and its ABA count equals the objects' own counters."""

from __future__ import annotations

import pytest

from t2biped.cli import build_parser
from t2biped.experiments.configs import ConfigSpec
from t2biped.loop.floor import count_batch, format_report, run_benchmark
from t2biped.sim import SimConfig


@pytest.mark.parametrize("estimator", ["srukf", "ekf", "none"])
def test_counted_aba_equals_the_process_counters(estimator: str) -> None:
    count = count_batch(SimConfig(estimator=estimator), [0, 1])
    src = count["sources"]
    assert sum(src.values()) == count["total"]
    # independent counts: the BipedProcess counters and one believed-ZMP evaluation per run-sample
    # (batched over the runs: no single pin.aba call is left)
    assert src.get("filter", 0) + src.get("look-ahead", 0) == count["process_n_aba"]
    assert src["plant"] == count["plant_n_aba"]
    assert src["believed ZMP"] == count["run_samples"]
    assert count["single"] == 0 and "single pin.aba" not in src
    assert src.get("other", 0) == 0
    if estimator == "srukf":  # 25 sigma points x DP5 (6 stages) x 2 substeps per predict
        n_predicts = count["run_samples"] - count["n_runs"]
        assert src["filter"] == 25 * 12 * n_predicts
        assert src["look-ahead"] == 12 * count["run_samples"]
    if estimator == "none":
        assert "filter" not in src and "look-ahead" not in src


def test_bench_floor_runs_at_tiny_sizes() -> None:
    result = run_benchmark(n_runs=2, rounds=1, grid_seeds=1, grid_rounds=1, grid_configs=[ConfigSpec("ctc")])
    assert result["batch"]["ratio"] > 1.0 and result["grid"]["ratio"] > 0
    text = format_report(result)
    assert "ABA floor" in text and "Table 3 grid" in text
    assert build_parser().parse_args(["bench", "floor"]).what == "floor"
