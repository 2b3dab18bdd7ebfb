"""The walking experiment: its tables recount from the saved records."""

import csv
import json

import numpy as np
import pytest

from t2biped.cli import main as cli
from t2biped.records.run_files import load_run
from t2biped.sim import summarize


def test_walk_files_match_records(tmp_path):
    out = tmp_path / "walk"
    code = cli(["walk", "--seeds", "2", "--steps", "2", "--plants", "rigid", "--readings", "model",
                "--presets", "calibrated", "--noise", "none", "--out", str(out), "--jobs", "1",
                "--save-runs", str(out / "runs"), "--no-progress"])
    assert code == 0
    rows = list(csv.DictReader(open(out / "walk.csv")))
    assert [r["configuration"] for r in rows][:2] == ["pid", "ctc"] and len(rows) == 6
    records = [load_run(p) for p in sorted((out / "runs").glob("*.npz"))]
    assert len(records) == 12
    for row in rows:
        mine = [r for r in records if _label(r) == row["configuration"]]
        assert len(mine) == 2
        walked = [summarize(r)["steps_walked"] for r in mine]
        assert float(row["steps_walked_mean"]) == np.mean(walked)
        survival = json.loads(row["survival"])
        assert survival == [np.mean([w >= s for w in walked]) for s in range(3)]
        # Why they ended, recounted from the records: a tip (true ZMP off the sole) or walking all.
        summaries = [summarize(r) for r in mine]
        tips = sum(1 for x in summaries if x["tipped"] and x["steps_walked"] < 2)
        assert int(row["ended_tip"]) == tips
        assert int(row["walked_all"]) == sum(x["steps_walked"] == 2 for x in summaries)
        assert int(row["ended_tip"]) + int(row["ended_fall"]) + int(row["walked_all"]) == 2
    assert (out / "survival.png").stat().st_size > 5000
    text = (out / "walk.md").read_text()
    assert "steps walked" in text and "MZSM of step 0, 1" in text and "Noise: none" in text


def _label(record):
    c = record.config
    est = "" if c["estimator"] == "none" else f"+{c['estimator']}"
    preset = f"@{c['preset']}" if c["controller"] in ("t1flc", "t2flc") else ""
    return f"{c['controller']}{est}{preset}"


def test_walk_says_why_its_runs_end_under_noise(tmp_path, capsys):
    out = tmp_path / "walk"
    code = cli(["walk", "--seeds", "1", "--steps", "2", "--plants", "rigid", "--readings", "model",
                "--presets", "calibrated", "--out", str(out), "--jobs", "1", "--no-progress"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "Noise: w, v ~ N(0, 0.001 I) (the paper's)" in printed and "ended by a tip" in printed
    assert "ended by" in (out / "walk.md").read_text()


def test_survival_curves_that_coincide_are_offset_and_say_so(tmp_path, monkeypatch):
    from t2biped.experiments import walk

    drawn = []
    import matplotlib.axes

    original = matplotlib.axes.Axes.step
    monkeypatch.setattr(matplotlib.axes.Axes, "step",
                        lambda self, x, y, *a, **k: drawn.append((np.asarray(y), k)) or original(self, x, y, *a, **k))
    rows = [{"plant": "rigid", "reading": "model", "configuration": c, "survival": [1.0, 0.0, 0.0],
             "steps": 2, "noise": 0.0} for c in ("a", "b", "c")]
    walk.survival_figure(rows, tmp_path / "s.png")
    ys = [y for y, _ in drawn]
    assert len({tuple(y) for y in ys}) == 3                       # no two drawn on top of each other
    assert np.allclose(np.mean(ys, axis=0), [1.0, 0.0, 0.0])       # offsets centred on the truth
    assert len({k["linestyle"] for _, k in drawn}) == 3


def test_walk_preview_gait_files_match_records(tmp_path, capsys):
    """`t2biped walk --gait preview --noise none`, computed torque on the true state: one row per plant, its
    walk metrics recounted from the saved records (meta["walk"], computed by the walk driver from the
    plant's measured forces)."""
    out = tmp_path / "walk"
    code = cli(["walk", "--gait", "preview", "--seeds", "2", "--steps", "2", "--plants", "rigid,mujoco",
                "--controllers", "ctc", "--estimators", "none", "--readings", "model", "--noise", "none",
                "--out", str(out), "--jobs", "1", "--save-runs", str(out / "runs"), "--no-progress"])
    assert code == 0
    assert "walked every step" in capsys.readouterr().out
    rows = {r["plant"]: r for r in csv.DictReader(open(out / "walk.csv"))}
    assert sorted(rows) == ["mujoco", "rigid"]
    records = [load_run(p) for p in sorted((out / "runs").glob("*.npz"))]
    assert len(records) == 4
    for plant, row in rows.items():
        mine = [r for r in records if r.config["plant"] == plant]
        assert len(mine) == 2 and all(r.config["gait_name"] == "preview" for r in mine)
        walks = [r.meta["walk"] for r in mine]
        walked = [summarize(r)["steps_walked"] for r in mine]
        assert walked == [w["steps_walked"] for w in walks] == [2, 2]
        assert float(row["steps_walked_mean"]) == 2.0 and json.loads(row["survival"]) == [1.0, 1.0, 1.0]
        assert float(row["distance_mean_m"]) == np.mean([w["distance"] for w in walks])
        assert float(row["speed_mean_m_s"]) == np.mean([w["speed"] for w in walks])
        assert float(row["min_margin_single_m"]) == min(w["min_margin_single"] for w in walks)
        assert float(row["mzsm_mean_m"]) == np.mean([w["mzsm"] for w in walks])
        assert float(row["max_flat_foot_pitch_deg"]) == max(w["max_flat_foot_pitch_deg"] for w in walks)
        assert int(row["scuffs"]) == sum(w["scuffs"] for w in walks) == 0
        # the walk metrics against the record's own arrays (single support: the stance sole's margin)
        rec = mine[0]
        single = rec["phase"] == 1  # PHASES: stand, single, double
        assert float(row["min_margin_single_m"]) == pytest.approx(rec["margin"][single].min(), abs=1e-12)
        assert 0.02 <= float(row["min_margin_single_m"]) < 0.05   # issue 21: >= 2 cm
        assert int(row["walked_all"]) == 2 and int(row["ended_fall"]) == 0
    assert float(rows["rigid"]["max_flat_foot_pitch_deg"]) < 1e-9   # welded: flat up to round-off
    assert 0.0 < float(rows["mujoco"]["max_flat_foot_pitch_deg"]) <= 1.0
    assert (out / "survival.png").stat().st_size > 5000
    text = (out / "walk.md").read_text()
    assert "preview gait" in text and "min margin (m)" in text and "falls (causes)" in text
