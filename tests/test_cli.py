import subprocess
import sys
from pathlib import Path

import pytest

from t2biped.cli import main
from t2biped.urdf import generate


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "t2biped", *args], capture_output=True, text=True, timeout=120)


def test_urdf_command_writes_generator_output(tmp_path, capsys):
    assert main(["urdf", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "biped7.urdf").read_text() == generate(root="trunk")
    assert (tmp_path / "biped7_stance.urdf").read_text() == generate(root="stance")


def test_info_prints_summary_and_zmp_trace(capsys):
    assert main(["info", "--samples", "3"]) == 0
    out = capsys.readouterr().out
    assert "mass=1.4800 kg" in out and "x_zmp" in out
    assert len([line for line in out.splitlines() if line.strip().startswith(("0.", "1."))]) == 3


@pytest.mark.parametrize("args, message", [
    (["info", "--samples", "1"], "--samples"),
    (["info", "--samples", "many"], "invalid int"),
    (["stroll"], "invalid choice"),
    ([], "required"),
])
def test_user_mistakes_exit_2_without_traceback(args, message):
    result = run_cli(*args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("args, message", [
    (["run", "--out", "/proc/t2biped-test/x.npz"], "error"),
    (["info", "--period", "0"], "--period"),
    (["urdf", "--out", __file__], "exists"),
    (["table3", "--presets", "paper,paper", "--seeds", "1"], "twice"),
    (["sweep", "--configs", "ctc", "--seeds", "1", "--min", "1e-3", "--max", "1e-3", "--points", "2"], "--points"),
])
def test_unwritable_paths_and_duplicates_exit_2(args, message):
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr


def test_diverged_estimator_is_a_failed_simulation_not_a_usage_error(tmp_path):
    result = run_cli("run", "--noise", "0.1", "--estimator", "ekf", "--process-noise-on", "state",
                     "--out", str(tmp_path / "x.npz"))
    assert result.returncode == 1
    assert "simulation failed" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "x.npz").exists()


def test_a_missing_optional_package_names_its_extra(tmp_path):
    """Meshcat is the `viz` extra: without it, replay says what to install (exit 2)."""
    code = ("import sys; sys.modules['meshcat'] = None\n"   # import meshcat -> ModuleNotFoundError
            "from t2biped.cli import main\n"
            f"sys.exit(main(['replay', '--html', {str(tmp_path / 'x.html')!r}, {str(tmp_path / 'r.npz')!r}]))")
    from t2biped.io import save_run
    from t2biped.sim import SimConfig, simulate

    save_run(simulate(SimConfig(estimator="none", process_noise=0.0, measurement_noise=0.0), 0), tmp_path / "r.npz")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "pip install 't2biped[viz]'" in result.stderr and "Traceback" not in result.stderr
