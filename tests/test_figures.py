"""``t2biped figures``: every image the site shows is written, valid and not blank.

The command runs once (``--fast``: 2 seeds, 3 estimators, a GIF frame every
8 samples) into a temporary folder; pixels are not compared with the
committed images, only that each file opens, has a size and more than one
colour. The replay screenshot needs Chromium: without it that image's
test skips, and the command must say it skipped it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from t2biped.cli import main
from t2biped.figures import IMAGES, TODO, make_figures
from t2biped.viz.browser import find_chromium

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Every image under docs/img that a page of the site references.
REFERENCED = sorted({name for page in DOCS.rglob("*.md")
                     for name in re.findall(r"\(img/([^)\s]+)\)", page.read_text())}
                    | set(re.findall(r"\(docs/img/([^)\s]+)\)", (ROOT / "README.md").read_text()))
                    | {name for page in DOCS.rglob("*.rst")
                       for name in re.findall(r"img/([\w.-]+\.(?:png|gif))", page.read_text())})
GIF_LIMIT = 2 * 1024 * 1024


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["figures", "--out", str(out), "--fast", "--no-progress"])
    return out, code, buf.getvalue()


def test_the_site_references_images_the_command_makes():
    assert REFERENCED, "no image references found in docs/"
    assert set(REFERENCED) <= set(IMAGES), set(REFERENCED) - set(IMAGES)
    # and no image the command makes goes unused
    assert set(IMAGES) <= set(REFERENCED), set(IMAGES) - set(REFERENCED)


def test_command_succeeds_and_names_what_is_missing(made):
    out, code, text = made
    assert code == 0, text
    assert re.search(r"figures: \d+ images written, \d+ skipped", text), text
    for name, _, _ in TODO:  # hooks for the figures that do not exist yet
        assert f"not yet: {name}" in text
        assert not (out / name).exists()
    if find_chromium() is None:
        assert "skipped" in text and "replay.png" in text and "Chromium" in text


@pytest.mark.parametrize("name", REFERENCED)
def test_image_is_written_valid_and_not_blank(made, name):
    out, _, text = made
    path = out / name
    if name == "typecompare.png" and not path.exists():
        assert "skipped" in text and "t2biped compare-types" in text, text
        pytest.skip("no finished T1-against-T2 study here: skipped with a message (never a weaker "
                    "one under its name); test_typecompare_figure draws it from a table")
    if name == "replay.png" and find_chromium() is None:
        assert not path.exists()
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; .ci/run installs it)")
    assert path.is_file(), f"{name} not written:\n{text}"
    assert path.stat().st_size > 5_000, path.stat().st_size
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == ("GIF" if name.endswith(".gif") else "PNG")
        assert min(im.size) >= 200, im.size
        frames = getattr(im, "n_frames", 1)
        rgb = np.asarray(im.convert("RGB"), dtype=float)
        assert rgb.std() > 10, "a single colour"
        coarse = rgb[::3, ::3].reshape(-1, 3) @ np.array([65536.0, 256.0, 1.0])
        assert len(np.unique(coarse)) > 8, "too few colours"
        if name.endswith(".gif"):
            assert frames > 2, frames
            im.seek(frames - 1)
            last = np.asarray(im.convert("RGB"), dtype=float)
            assert np.abs(last - rgb).mean() > 0.1, "the robot does not move"
    if name.endswith(".gif"):
        assert path.stat().st_size < GIF_LIMIT


def test_committed_images_are_small():
    for name in IMAGES:
        path = DOCS / "img" / name
        assert path.is_file(), f"docs/img/{name} is not committed (run t2biped figures)"
        limit = GIF_LIMIT if name.endswith(".gif") else 400_000
        assert path.stat().st_size < limit, (name, path.stat().st_size)


def test_without_chromium_the_screenshot_is_skipped_with_a_message(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("T2BIPED_CHROMIUM", "no-such-browser-t2biped")
    code = main(["figures", "--out", str(tmp_path), "--only", "replay.png", "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0
    assert not (tmp_path / "replay.png").exists()
    assert "skipped" in text and "no Chromium found" in text
    assert "1 skipped (replay.png)" in text


def test_progress_bar_counts_runs_failures_and_eta(tmp_path, capsys):
    report = make_figures(tmp_path, only=["strip_none.png"], progress=True, log=None)
    err = capsys.readouterr().err
    assert report.runs == 1 and report.runs_failed == 0
    assert "figures" in err and "1/1" in err and "failed=0" in err, err
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d", err), err  # elapsed < remaining (the ETA)


def test_bad_options_are_usage_errors(tmp_path, capsys):
    assert main(["figures", "--out", str(tmp_path), "--only", "nope.png"]) == 2
    assert "unknown image 'nope.png'" in capsys.readouterr().err


def test_typecompare_figure_draws_from_a_table(tmp_path):
    from t2biped.experiments.typecompare import CONTROLLERS, _figure

    rows = [{"reading": r, "model_error": e, "controller": name, "mzsm": 0.01 + e / 10 + 0.001 * i,
             "mzsm_ci_low": 0.005, "mzsm_ci_high": 0.03, "tip_rate": min(1.0, e + 0.1 * i)}
            for r in ("model", "state") for e in (0.0, 0.1, 0.2) for i, (name, _, _) in enumerate(CONTROLLERS)]
    path = _figure(rows, tmp_path / "typecompare.png")
    with Image.open(path) as im:
        assert im.format == "PNG" and min(im.size) >= 200


def test_without_a_study_typecompare_png_is_kept_not_replaced(tmp_path, monkeypatch, capsys):
    """An existing picture stays byte-identical: no reduced study is drawn over it."""
    monkeypatch.chdir(tmp_path)  # no out/typecompare/typecompare.csv here
    (tmp_path / "img").mkdir()
    kept = tmp_path / "img" / "typecompare.png"
    kept.write_bytes(b"the full study's picture")
    report = make_figures(tmp_path / "img", only=["typecompare.png"], progress=False, log=None)
    assert kept.read_bytes() == b"the full study's picture"
    assert "typecompare.png" in report.skipped and "compare-types" in report.skipped["typecompare.png"]
    assert report.runs == 0


def test_without_a_terminal_progress_goes_to_the_log_as_lines(tmp_path, capsys):
    make_figures(tmp_path, only=["strip_none.png", "strip_model.png"], progress=None, log=None)
    err = capsys.readouterr().err   # pytest's capture is not a terminal
    assert "figures: strip_none.png..." in err and "figures: 2 of 2 runs (0 failed)" in err, err
    assert "\r" not in err


def test_failed_runs_are_named(tmp_path, capsys):
    code = main(["figures", "--out", str(tmp_path), "--only", "figure4.png", "--seeds", "1",
                 "--estimators", "pf,srukf", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0
    n_failed = int(re.search(r"runs \((\d+) failed\)", out).group(1))
    assert n_failed == 1 and out.count("\n  - ") == n_failed  # the bootstrap PF diverges at seed 0
    assert "failed runs (" in out and "  - pf (" in out


def test_gait_sweep_png_is_redrawn_from_a_finished_sweep_or_a_reduced_one(tmp_path, monkeypatch, capsys):
    """The heat map reads a finished `walk-sweep` CSV back to the rows it was written from; without one
    it runs the reduced sweep (MuJoCo, REDUCED_SWEEP_STEPS steps) and says so."""
    from t2biped import figures
    from t2biped.experiments import gait_sweep as sweep

    rows = [{"plant": "mujoco", "step_length": L, "step_time": 0.8, "double_support_fraction": f,
             "double_support": 0.8 * f, "com_height": 0.26, "steps": 4, "steps_walked": 4 if L < 0.1 else 2,
             "fell": L >= 0.1, "reachable": True, "min_margin_single": 0.03 + L / 10,
             "max_flat_foot_pitch_deg": 0.1, "scuffs": 0, "speed": 0.1, "fall_cause": ""}
            for L in (0.04, 0.1) for f in (0.25, 0.5)]
    sweep.write_gait_sweep(rows, tmp_path / "sweep")
    monkeypatch.setattr(figures, "GAIT_SWEEP_CSV", tmp_path / "sweep" / "gait_sweep.csv")
    back, source = figures.gait_sweep_rows()
    assert source.startswith("redrawn from")
    for a, b in zip(rows, back):
        for key in ("step_length", "double_support_fraction", "steps_walked", "fell", "reachable",
                    "min_margin_single"):
            assert b[key] == pytest.approx(a[key]), key
    calls = []
    monkeypatch.setattr(figures, "GAIT_SWEEP_CSV", tmp_path / "none.csv")
    monkeypatch.setattr(sweep, "gait_sweep", lambda **kw: calls.append(kw) or rows)
    code = main(["figures", "--out", str(tmp_path / "img"), "--only", "gait_sweep.png", "--no-progress"])
    assert code == 0 and calls == [{"plants": ("mujoco",), "steps": figures.REDUCED_SWEEP_STEPS}]
    assert "a reduced sweep" in capsys.readouterr().out
    assert (tmp_path / "img" / "gait_sweep.png").stat().st_size > 5000
