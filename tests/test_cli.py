import subprocess
import sys
from pathlib import Path

import pytest

from t2biped.cli import main
from t2biped.robot.urdf import generate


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
    result = run_cli("run", "--gait", "paper", "--noise", "0.1", "--estimator", "ekf", "--process-noise-on", "state",
                     "--out", str(tmp_path / "x.npz"))
    assert result.returncode == 1
    assert "simulation failed" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "x.npz").exists()


def test_a_missing_optional_package_names_its_extra(tmp_path):
    """Meshcat is the `viz` extra: without it, replay says what to install (exit 2)."""
    code = ("import sys; sys.modules['meshcat'] = None\n"   # import meshcat -> ModuleNotFoundError
            "from t2biped.cli import main\n"
            f"sys.exit(main(['replay', '--html', {str(tmp_path / 'x.html')!r}, {str(tmp_path / 'r.npz')!r}]))")
    from t2biped.records.run_files import save_run
    from t2biped.sim import SimConfig, simulate

    save_run(simulate(SimConfig(estimator="none", process_noise=0.0, measurement_noise=0.0), 0), tmp_path / "r.npz")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "pip install 't2biped[viz]'" in result.stderr and "Traceback" not in result.stderr


def _all_actions(parser, path=()):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _all_actions(sub, path + (name,))
        elif not isinstance(action, argparse._HelpAction):
            yield path, parser, action


def test_every_option_has_help_and_shows_its_default():
    import argparse

    from t2biped.cli import build_parser

    for path, parser, action in _all_actions(build_parser()):
        where = f"t2biped {' '.join(path)} {'/'.join(action.option_strings) or action.dest}"
        assert action.help and action.help != argparse.SUPPRESS, f"{where}: no help text"
        if action.option_strings and action.default not in (None, False, argparse.SUPPRESS):
            text = parser.formatter_class("x")._get_help_string(action) % {"default": action.default}
            assert "default" in text, f"{where}: default {action.default!r} not shown"


@pytest.mark.parametrize("args, hint", [
    (["run", "--seeds", "3"], "did you mean --seed"),
    (["run", "--plant", "mojoco"], "did you mean mujoco?"),
    (["rnu"], "did you mean run?"),
    (["table3", "--sedes", "3", "--out", "/nonexistent/x"], "did you mean --seeds"),
])
def test_near_miss_gets_did_you_mean(args, hint):
    result = run_cli(*args)
    assert result.returncode == 2 and hint in result.stderr and "Traceback" not in result.stderr


def test_top_level_help_is_plain_text():
    result = run_cli("--help")
    assert result.returncode == 0 and "``" not in result.stdout and "t2biped run" in result.stdout
