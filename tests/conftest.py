"""Shared fixtures: models, seeded generators, a peer robot from example-robot-data."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from t2biped.model import floating_model, stance_model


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
