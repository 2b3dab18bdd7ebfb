"""What ``t2biped run`` prints: the docs' sample is the real output, and the words match the numbers.

The verdict is checked against the record it describes (a tip where the
margin says so, a fall where the plant says so), on both plants.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from t2biped.cli import main
from t2biped.records.run_files import load_run

ROOT = Path(__file__).resolve().parents[1]
GETTING_STARTED = ROOT / "docs" / "getting-started.md"
BLOCK = re.compile(r"(<!-- main-job-output:begin -->\n```text\n)(.*?)(\n```\n<!-- main-job-output:end -->)", re.S)
#: The README's first command, after the install: the main job, a walk.
MAIN_JOB = (ROOT / "README.md").read_text().split("```bash\n", 1)[1].splitlines()[0].split("t2biped ", 1)[1].split()
#: The paper's one-step reproduction, one flag away.
PAPER_JOB = [*MAIN_JOB[:-2], "--gait", "paper", "--out", "run.npz"]


def _run(args, tmp_path, capsys, monkeypatch) -> tuple[int, str]:
    monkeypatch.chdir(tmp_path)
    status = main(args)
    return status, capsys.readouterr().out


@pytest.mark.parametrize("name, args, status", [("main-job-output", MAIN_JOB, 0), ("paper-step-output", PAPER_JOB, 0)])
def test_docs_samples_are_the_real_output(name, args, status, tmp_path, capsys, monkeypatch):
    """The main job's (the walk's) and the paper step's samples in docs/getting-started.md.
    Regenerate with T2BIPED_WRITE_DOCS=1 (then review the diff)."""
    got, out = _run(args, tmp_path, capsys, monkeypatch)
    assert got == status
    # The replay hint depends on whether the viz extra is installed, not on the run.
    out = out.replace(" (after pip install -e '.[viz]')", "").rstrip("\n")
    block = re.compile(BLOCK.pattern.replace("main-job-output", name), re.S)
    text = GETTING_STARTED.read_text()
    match = block.search(text)
    assert match, f"docs/getting-started.md has no {name} block"
    if os.environ.get("T2BIPED_WRITE_DOCS") == "1":
        GETTING_STARTED.write_text(block.sub(lambda m: m.group(1) + out + m.group(3), text))
        return
    assert match.group(2) == out, "stale sample: rerun with T2BIPED_WRITE_DOCS=1"


def _numbers(out: str, label: str) -> float:
    return float(re.search(re.escape(label) + r"\s+([+-]?[0-9.]+)", out).group(1))


def test_main_job_explains_a_tip_beside_a_positive_mzsm(tmp_path, capsys, monkeypatch):
    status, out = _run(PAPER_JOB, tmp_path, capsys, monkeypatch)
    record = load_run(tmp_path / "run.npz")
    margin = record["margin"]
    first = int(np.flatnonzero(margin < 0)[0])
    assert margin.mean() > 0 and margin.min() < 0  # the case the words must explain
    assert f"The true ZMP left the sole at sample {first}" in out
    assert "The mean margin is positive because" in out
    assert f"{(margin >= 0).sum()} of the {len(margin)} samples" in out
    assert _numbers(out, "MZSM, the mean margin over the run (eq. 34)") == pytest.approx(margin.mean(), abs=5e-5)
    assert "zero-moment point" in out and "docs/glossary.md" in out
    assert "--filter-q 1e-9" in out.split("next:")[1]  # the next command to try


def test_matched_filter_walks_the_step_and_says_so(tmp_path, capsys, monkeypatch):
    status, out = _run(PAPER_JOB + ["--filter-q", "1e-9"], tmp_path, capsys, monkeypatch)
    record = load_run(tmp_path / "run.npz")
    assert status == 0 and record["margin"].min() > 0
    assert "verdict: WALKED THE STEP" in out and "FELL" not in out


def test_mujoco_noise_free_step_reports_no_tip_and_a_zmp_on_the_measured_cop(tmp_path, capsys, monkeypatch):
    """The MuJoCo ZMP is the measured CoP: the foot stays flat, so no tip and no margin below zero."""
    args = ["run", "--gait", "paper", "--plant", "mujoco", "--noise", "none", "--out", "m.npz"]
    status, out = _run(args, tmp_path, capsys, monkeypatch)
    record = load_run(tmp_path / "m.npz")
    assert status == 0
    assert record["heel_contact"].all() and record["toe_contact"].all()
    assert record["margin"].min() > 0 and "verdict: WALKED THE STEP" in out
    # The ZMP is the CoP of both feet: single support (no swing-foot load) it is the stance CoP.
    single = record["support"][:, 0] == record.meta["heel_x"]
    np.testing.assert_allclose(record["zmp_true"][single, 0], record["cop"][single, 0] - record["foot_pose"][single, 0],
                               atol=1e-9)


def test_mujoco_zmp_stays_in_the_loaded_soles_even_in_a_fall(tmp_path, capsys, monkeypatch):
    """The measured CoP cannot leave the soles that carry load: no margin below the edge tolerance,
    no huge ZMP from an unloading foot, and the words say FELL where the plant says so."""
    from t2biped.records.metrics import CONTACT_EDGE_TOLERANCE

    status, out = _run(["run", "--gait", "paper", "--plant", "mujoco", "--out", "m.npz"], tmp_path, capsys, monkeypatch)
    record = load_run(tmp_path / "m.npz")
    loaded = record["ground_force"][:, 2] > 0
    assert record.meta["physical_fall"] and status == 1 and "verdict: FELL at t =" in out
    assert (record["margin"][loaded] >= -CONTACT_EDGE_TOLERANCE).all()
    width = record["support"][:, 1] - record["support"][:, 0]
    assert (record["margin"] <= width / 2 + 1e-12).all()


def test_walk_report_matches_its_record(tmp_path, capsys, monkeypatch):
    """The walk's words and numbers are those of the saved record (a short sensed walk on MuJoCo)."""
    args = ["run", "--gait", "preview", "--plant", "mujoco", "--controller", "ctc", "--estimator", "srukf",
            "--noise", "paper", "--steps", "1", "--out", "walk.npz"]
    status, out = _run(args, tmp_path, capsys, monkeypatch)
    record = load_run(tmp_path / "walk.npz")
    w = record.meta["walk"]
    assert status == (1 if w["fell"] else 0)
    assert f"steps walked                                {w['steps_walked']} of 1" in out
    assert _numbers(out, "MZSM, the mean margin over the walk") == pytest.approx(np.mean(record["margin"]), abs=5e-5)
    assert _numbers(out, "minimum margin (all samples)") == pytest.approx(np.min(record["margin"]), abs=5e-5)
    err = record["x_est"][:, :6] - record["x_true"][:, :6]
    mse = float(re.search(r"estimation MSE\s+([0-9.e+-]+)", out).group(1))
    assert mse == pytest.approx(np.mean(err ** 2), rel=1e-3)
    nees = float(re.search(r"NEES \(consistency, dimension 14\)\s+mean ([0-9.]+)", out).group(1))
    assert nees == pytest.approx(np.mean(record["nees"]), abs=5e-3)
    assert ("verdict: WALKED 1 OF 1 STEPS" in out) != w["fell"]
    assert "t2biped replay walk.npz" in out and "t2biped run --gait paper" in out
