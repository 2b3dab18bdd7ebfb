"""The machine a benchmark ran on, in one line: what decides its speed and its last bits.

A speed ratio holds for one machine (the loop's ratio over its ABA floor was 1.40x-1.54x on one EPYC
and 1.21x on another, docs/results.md "On a new machine"), so every benchmark report names it:
the processor, NumPy's active SIMD dispatch targets (AVX-512 kernels round differently from AVX2
ones), OpenBLAS's kernel family, and the versions of Python, NumPy, SciPy and Pinocchio.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

import numpy as np

__all__ = ["cpu_model", "simd_targets", "blas_kernels", "describe"]


def cpu_model() -> str:
    """The processor's model name from /proc/cpuinfo (Linux), else :func:`platform.processor`."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def simd_targets() -> str:
    """NumPy's SIMD dispatch targets this processor supports (comma-separated; "" if NumPy hides them)."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as umath
    features = getattr(umath, "__cpu_features__", {})
    return ",".join(t for t in getattr(umath, "__cpu_dispatch__", ()) if features.get(t))


def blas_kernels() -> str:
    """The BLAS libraries loaded by NumPy and SciPy and their kernel families, e.g. "openblas Haswell"."""
    import scipy.linalg  # noqa: F401  (loads SciPy's own BLAS, so that threadpool_info lists it)
    from threadpoolctl import threadpool_info

    return ",".join(sorted({f"{i.get('internal_api')} {i.get('architecture')}" for i in threadpool_info()
                            if i.get("user_api") == "blas"}))


def describe() -> str:
    """One line: processor, CPUs, SIMD targets, BLAS kernels, Python, NumPy, SciPy and Pinocchio versions."""
    import pinocchio
    import scipy

    return (f"{cpu_model()} ({platform.machine()}, {os.cpu_count()} CPUs; SIMD {simd_targets() or 'unknown'}; "
            f"BLAS {blas_kernels() or 'unknown'}); Python {platform.python_version()}, NumPy {np.__version__}, "
            f"SciPy {scipy.__version__}, Pinocchio {pinocchio.__version__}")
