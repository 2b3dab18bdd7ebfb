"""Reference runs of the biped loop and of the single-run filters, saved on
the base commit of issue 25 (45615df) by ``python tests/_loop_reference.py
--write``; the tests in test_estimation_loop_reference.py compare today's
numbers with them.

Bit-for-bit only where the comparison is meaningful: the same numpy, scipy,
Pinocchio, processor, SIMD targets and OpenBLAS kernels as when they were
saved (:func:`fingerprint`; same kernels, same order of operations).
Elsewhere other kernels round differently, and the comparison falls back
to a relative 1e-8 (11 samples of a stable closed loop; rounding
differences of 1e-16 grow by far less than that).
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).with_name("data")
LOOP_ESTIMATORS = ("srukf", "ukf", "ekf", "pf")


def fingerprint() -> str:
    """What decides the kernels and so the last bits: the libraries' versions, the processor, the
    SIMD targets numpy dispatches to on it (AVX-512 sin/exp kernels round differently from AVX2
    ones) and OpenBLAS's kernel family (:mod:`t2biped.benchmarks.machine`). The model name alone
    is not enough: two EPYC generations both read "AMD EPYC", and gave records 1e-14 apart."""
    import pinocchio
    import scipy

    from t2biped.benchmarks.machine import blas_kernels, cpu_model, simd_targets

    return (f"numpy {np.__version__}; scipy {scipy.__version__}; pin {pinocchio.__version__}; "
            f"{platform.machine()}; {cpu_model()}; simd {simd_targets()}; blas {blas_kernels()}")


def loop_config(estimator: str):
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig

    return SimConfig(controller="t2flc", estimator=estimator, preset="calibrated", n_particles=50,
                     gait=GaitParams(step_time=0.25))


LOOP_SEED = 11

# A 3-state nonlinear model for the single-run filters (PD Q: the unchanged path).
Q_REF = np.array([[1e-3, 2e-4, 0], [2e-4, 2e-3, 1e-4], [0, 1e-4, 5e-4]])
R_REF = np.diag([1e-2, 4e-3])
X0_REF = np.array([0.3, -0.2, 0.1])
P0_REF = np.diag([0.1, 0.2, 0.05])


def f_ref(X, u):
    return np.column_stack([X[:, 0] + 0.1 * X[:, 1], X[:, 1] - 0.1 * np.sin(X[:, 0]),
                            0.9 * X[:, 2] + 0.05 * X[:, 0] ** 2])


def h_ref(X):
    return np.column_stack([np.hypot(X[:, 0], X[:, 2] + 2.0), X[:, 1]])


def single_cases():
    from t2biped.estimation import EKF, SRUKF, UKF

    a = (f_ref, h_ref, Q_REF, R_REF, X0_REF, P0_REF)
    return {"srukf": lambda: SRUKF(*a), "srukf_a": lambda: SRUKF(*a, alpha=1e-3),
            "srukf_nofold": lambda: SRUKF(*a, w0_in_qr=False),
            "ukf": lambda: UKF(*a), "ukf_a": lambda: UKF(*a, alpha=1e-3), "ekf": lambda: EKF(*a)}


def single_runs() -> dict[str, np.ndarray]:
    zs = np.random.default_rng(5).normal(size=(8, 2)) * 0.1 + np.array([2.1, -0.2])
    out = {}
    for name, make in single_cases().items():
        flt, xs, Ps = make(), [], []
        for k, z in enumerate(zs):
            flt.predict()
            flt.update(None if k == 3 else z)
            xs.append(np.array(flt.x))
            Ps.append(np.array(flt.P))
        out[name + "_x"], out[name + "_P"] = np.array(xs), np.array(Ps)
    return out


def write() -> None:  # pragma: no cover - run by hand on the base commit
    from t2biped.records.run_files import save_run
    from t2biped.sim import simulate

    DATA.mkdir(exist_ok=True)
    for est in LOOP_ESTIMATORS:
        save_run(simulate(loop_config(est), seed=LOOP_SEED), DATA / f"loop_reference_{est}.npz")
    np.savez(DATA / "single_filter_reference.npz", **single_runs())
    (DATA / "reference_fingerprint.json").write_text(json.dumps({"fingerprint": fingerprint()}))


if __name__ == "__main__" and "--write" in sys.argv:  # pragma: no cover
    write()
