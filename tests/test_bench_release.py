"""``t2biped bench release``: the machinery, on today's code against itself (a ratio of about 1).

The real comparison (against the previous release, minutes of CPU) is the benchmark's, not a test's.
"""

from __future__ import annotations

import subprocess

import pytest

from t2biped.benchmarks import release


def _in_git_checkout() -> bool:
    try:
        release._checkout_root()
        subprocess.run(["git", "-C", str(release._checkout_root()), "rev-parse", "HEAD"], check=True,
                       capture_output=True, timeout=30)
        return True
    except (release.ReleaseBenchError, subprocess.SubprocessError, OSError):
        return False


@pytest.mark.slow
@pytest.mark.skipif(not _in_git_checkout(), reason="bench release needs a git checkout")
def test_today_against_itself_is_a_ratio_near_one():
    result = release.run_benchmark(ref="HEAD", seeds=1, rounds=2)
    assert result.old_runs == result.new_runs > 0
    assert all(r > 0 for r in result.old_per_run + result.new_per_run)
    # The same code twice: per-run CPU agrees to within the noise of a few seconds of CPU.
    assert all(0.5 < r < 2.0 for r in result.ratios), result.ratios
    text = release.format_report(result)
    assert "faster per run" in text and "target >= 8x" in text


def test_an_unknown_commit_is_a_clear_error(tmp_path):
    if not _in_git_checkout():
        pytest.skip("bench release needs a git checkout")
    with pytest.raises(release.ReleaseBenchError, match="cannot export"):
        release.export_release("no-such-commit-t2biped", tmp_path)


def test_a_tree_is_byte_compiled_in_place_and_a_syntax_error_is_named(tmp_path):
    src = tmp_path / "src"
    (src / "pkg").mkdir(parents=True)
    (src / "pkg" / "__init__.py").write_text("VALUE = 1\n")
    release.compile_tree(src)
    assert [p.relative_to(src).parts[:2] for p in src.rglob("*.pyc")] == [("pkg", "__pycache__")]
    (src / "pkg" / "broken.py").write_text("def (:\n")
    with pytest.raises(release.ReleaseBenchError, match="cannot byte-compile"):
        release.compile_tree(src)


def test_the_machine_line_names_what_decides_a_benchmarks_speed():
    import platform

    import numpy as np
    import pinocchio

    from t2biped.benchmarks import machine

    line = machine.describe()
    for part in (platform.machine(), f"NumPy {np.__version__}", f"Pinocchio {pinocchio.__version__}",
                 machine.cpu_model(), machine.simd_targets(), machine.blas_kernels()):
        assert part in line, (part, line)
    assert machine.blas_kernels()  # NumPy and SciPy each load a BLAS; threadpoolctl lists them
