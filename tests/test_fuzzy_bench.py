"""The fuzzy benchmark runs and reports consistently (timings are not asserted)."""

from __future__ import annotations

import sys

import pytest

from t2biped.fuzzy import bench


def test_benchmark_runs_small_and_reports():
    pytest.importorskip("pyit2fls")
    r = bench.run_benchmark(
        n_batch=300, n_compare=12, seed=3, n_single=50, n_pyit2fls=2, repeats=1
    )
    assert r["preset"] == "paper" and r["n_rules"] == 35
    for key in ("t2flc_single_us", "t2flc_batch_us_per_input", "pyit2fls_single_us", "speedup_single"):
        assert r[key] > 0.0
    assert r["speedup_single"] == pytest.approx(r["pyit2fls_single_us"] / r["t2flc_single_us"])
    for name in ("km", "ekm"):
        n_bad = r[f"{name}_disagreements"]
        assert 0 <= n_bad <= 12
        assert (n_bad == 0) == (r[f"{name}_max_abs_error"] <= r["tolerance"])
    # pyit2fls's full system (its own discretized centroids) lands within
    # micrometres of ours: the same controller was built.
    assert r["pyit2fls_output_max_abs_diff"] < 1e-6
    text = bench.format_report(r)
    assert "T2FLC single inference" in text and "EKM_algorithm" in text
    assert f"{r['km_disagreements']:4d} / 12" in text


def test_missing_pyit2fls_gives_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyit2fls", None)  # makes `import pyit2fls` fail
    with pytest.raises(ImportError, match="pip install pyit2fls"):
        bench.run_benchmark(n_batch=10, n_compare=1)
