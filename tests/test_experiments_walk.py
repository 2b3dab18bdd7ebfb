"""The walking experiment: its tables recount from the saved records."""

import csv
import json

import numpy as np

from t2biped.cli import main as cli
from t2biped.io import load_run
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
    assert (out / "survival.png").stat().st_size > 5000
    assert "steps walked" in (out / "walk.md").read_text()


def _label(record):
    c = record.config
    est = "" if c["estimator"] == "none" else f"+{c['estimator']}"
    preset = f"@{c['preset']}" if c["controller"] in ("t1flc", "t2flc") else ""
    return f"{c['controller']}{est}{preset}"
