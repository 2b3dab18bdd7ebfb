"""Shared fixtures: models, seeded generators, a peer robot from example-robot-data."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from t2biped.robot.model import floating_model, stance_model


#: Tests of 2 s or more (measured with --durations on a 2-core machine): `pytest -m "not slow"`
#: leaves them out for a quick loop; the README's test command runs everything.
SLOW_TESTS = (
    "tests/test_docs.py::test_sphinx_builds_with_warnings_as_errors",
    "tests/test_stability.py::test_pid_search_runs_and_improves_on_the_default",
    "tests/test_figures.py::",
    "tests/test_tuning_cli.py::",
    "tests/test_tuning_provenance.py::test_tuned_preset_file_is_reproducible_and_records_its_provenance",
    "tests/test_experiments_store.py::test_an_interrupted_grid_keeps_its_runs_and_resumes_to_the_same_tables",
    "tests/test_experiments_store.py::test_dask_reschedules_the_chunk_of_a_killed_worker",
    "tests/test_experiments_store.py::test_resume_after_losing_part_of_the_store_gives_the_same_tables",
    "tests/test_viz_browser.py::",
    "tests/test_experiments_outputs.py::test_table3_files_match_records",
    "tests/test_experiments_outputs.py::test_filters_files_match_records",
    "tests/test_experiments_outputs.py::test_filters_replay_mode_driver_matches_closed_loop",
    "tests/test_store_faults.py::test_a_file_size_limit_hit_by_the_store_stops_the_grid_with_status_75",
    "tests/test_store_faults.py::test_a_lock_held_mid_grid_beyond_store_timeout_stops_it_naming_the_pid",
    "tests/test_output_sets.py::test_cli_table3_keeps_the_old_set_when_a_write_fails",
    "tests/test_signals.py::test_loky_workers_exit_within_seconds_of_sigkill_of_the_main_process",
    "tests/test_fuzzy_sets.py::test_it2_membership_matches_paper_formulas_pointwise",
)


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "slow: a test of 2 s or more (deselect with -m 'not slow')")


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        if item.nodeid.startswith(SLOW_TESTS):
            item.add_marker(pytest.mark.slow)


def pytest_report_header(config) -> list[str]:
    """What the suite runs on: a failure report then names the numerical stack."""
    import importlib.metadata as md
    import platform

    versions = []
    for dist in ("numpy", "scipy", "pin", "mujoco", "filterpy", "pyit2fls"):
        try:
            versions.append(f"{dist} {md.version(dist)}")
        except md.PackageNotFoundError:
            versions.append(f"{dist} (not installed)")
    lines = [f"t2biped stack: Python {platform.python_version()}, " + ", ".join(versions)]
    try:
        import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, so it is listed too)
        from threadpoolctl import threadpool_info

        blas = [f"{i.get('internal_api')} {i.get('version')} kernel {i.get('architecture')} "
                f"({i.get('num_threads')} threads, {Path(i.get('filepath', '')).name})"
                for i in threadpool_info() if i.get("user_api") == "blas"]
        lines.append("BLAS: " + ("; ".join(blas) if blas else "none loaded"))
    except ImportError:  # threadpoolctl comes with the test extra
        lines.append("BLAS: unknown (threadpoolctl not installed)")
    return lines


def example_robot_data_dir() -> Path:
    """``robots/`` of example-robot-data >= 6 (URDFs only, no Python module)."""
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError("example-robot-data robots/ folder not found on sys.path")


@pytest.fixture(scope="session")
def stance():
    model = stance_model()
    return model, model.createData()


@pytest.fixture(scope="session")
def floating():
    model = floating_model()
    return model, model.createData()


@pytest.fixture(scope="session")
def bolt():
    """Bolt (a small biped) on a free-flyer base, from example-robot-data."""
    robots = example_robot_data_dir()
    urdf = robots / "bolt_description" / "robots" / "bolt.urdf"
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    return model, model.createData()


@pytest.fixture
def rng():
    return np.random.default_rng(20131201)
