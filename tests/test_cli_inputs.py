"""Numeric command-line inputs are bounded: a user's mistake is one line on
stderr and exit status 2, never an OverflowError/MemoryError traceback nor a
page with ``fps: inf``."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from t2biped.cli import MAX_SAMPLES, PERIOD_RANGE, main
from t2biped.viz import ReplayError, render_html
from t2biped.viz.demo import demo_record
from t2biped.viz.scene import MAX_FPS, MIN_FPS

DT = 0.025


def usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("period", ["1e-300", "0", "-1", "nan", "inf", "1e-4", "1e7", "soon"])
def test_info_period_out_of_range_is_a_usage_error(period, capsys):
    err = usage_error(["info", "--period", period], capsys)
    assert "--period" in err


@pytest.mark.parametrize("samples", ["1e11", "100000000000", str(MAX_SAMPLES + 1), "1", "-5"])
def test_info_samples_out_of_range_is_a_usage_error(samples, capsys):
    err = usage_error(["info", "--samples", samples], capsys)
    assert "--samples" in err


def test_info_bounds_themselves_work(capsys):
    assert main(["info", "--samples", "2", "--period", str(PERIOD_RANGE[1])]) == 0
    assert "x_zmp" in capsys.readouterr().out


def test_info_extreme_period_as_a_process_exits_2():
    result = subprocess.run([sys.executable, "-m", "t2biped", "info", "--period", "1e-300"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--period" in result.stderr
    assert "Traceback" not in result.stderr and "OverflowError" not in result.stderr


@pytest.mark.parametrize("seed", ["-1", "x"])
def test_run_seed_is_checked_by_argparse(seed, capsys):
    assert "--seed" in usage_error(["run", "--seed", seed], capsys)


# --- replay --speed: the frame rate must be finite and sensible ---------------------

@pytest.fixture(scope="module")
def record():
    return demo_record(9, DT)


@pytest.mark.parametrize("speed", [1e308, 1e300, MAX_FPS * DT * 2, MIN_FPS * DT / 2, 1e-300, 5e-324])
def test_speed_giving_an_absurd_frame_rate_is_refused(speed, record):
    with pytest.raises(ReplayError, match=r"speed .* frames per second"):
        render_html(record, speed=speed)


@pytest.mark.parametrize("speed", [MAX_FPS * DT, MIN_FPS * DT, 1.0])
def test_speeds_at_the_bounds_give_finite_fps(speed, record):
    from t2biped.viz import embedded_commands

    (anim,) = [c for c in embedded_commands(render_html(record, speed=speed))
               if c["type"] == "set_animation"]
    rates = {a["clip"]["fps"] for a in anim["animations"]}
    assert len(rates) == 1
    (fps,) = rates
    assert math.isfinite(fps) and fps == pytest.approx(speed / DT)
    assert MIN_FPS * (1 - 1e-9) <= fps <= MAX_FPS * (1 + 1e-9)


def test_cli_speed_1e308_exits_2_and_writes_no_page(tmp_path, record, capsys):
    from t2biped.records.run_files import save_run

    run = save_run(record, tmp_path / "run.npz")
    out = tmp_path / "x.html"
    assert main(["replay", str(run), "--html", str(out), "--speed", "1e308"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "speed" in err and "Traceback" not in err
    assert not out.exists()
