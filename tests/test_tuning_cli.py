"""t2biped tune and compare-types, end to end on tiny budgets."""

import csv

import numpy as np
import pytest

from t2biped.cli import main as cli
from t2biped.fuzzy import T1FLC, T2FLC
from t2biped.sim import SimConfig, simulate_many, summarize

TINY = ["--budget", "48", "--seeds", "1", "--holdout", "2", "--noise", "none", "--estimator", "none",
        "--no-progress", "--jobs", "1"]


def test_tune_writes_a_reproducible_preset_that_loads(tmp_path, capsys):
    a, b = tmp_path / "a" / "t1.toml", tmp_path / "b" / "t1.toml"
    assert cli(["tune", "--type", "t1", "--out", str(a), *TINY]) == 0
    assert cli(["tune", "--type", "t1", "--out", str(b), *TINY]) == 0
    text = capsys.readouterr().out
    assert "held-out seeds 1000-1001" in text and "training seeds 0-0" in text
    assert a.read_text().replace("name = \"t1\"", "") == b.read_text().replace("name = \"t1\"", "")
    preset = T1FLC.from_preset(a).preset
    assert preset.provenance["training_seeds"] == [0] and preset.provenance["budget"] == 48
    # the tuned preset runs in the loop from its path, in our frames
    rec = simulate_many(SimConfig(controller="t1flc", preset=str(a), estimator="none", process_noise=0,
                                  measurement_noise=0), [0])[0]
    assert np.isfinite(summarize(rec)["mzsm"])
    assert (a.parent / "t1.toml.ckpt.json").is_file()


def test_tune_resumes_from_its_checkpoint(tmp_path):
    out = tmp_path / "t2.toml"
    assert cli(["tune", "--out", str(out), *TINY]) == 0
    first = out.read_bytes()
    assert cli(["tune", "--out", str(out), *TINY]) == 0  # the finished checkpoint is taken as it is
    assert out.read_bytes() == first
    assert T2FLC.from_preset(out).preset.provenance["nfev"] == 48


@pytest.mark.parametrize("args", [["--out", "x.txt"], ["--out", "x.toml", "--model-error", "1.5"],
                                  ["--out", "x.toml", "--type", "t3"]])
def test_tune_usage_errors_exit_2(tmp_path, args, capsys):
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    with pytest.raises(SystemExit) as exc:
        code = cli(["tune", *args, *TINY])
        raise SystemExit(code)
    assert exc.value.code == 2


def test_compare_types_rows_are_the_controllers_on_held_out_seeds(tmp_path):
    out = tmp_path / "tc"
    assert cli(["compare-types", "--out", str(out), "--readings", "model", "--model-errors", "0",
                "--budget", "48", "--seeds", "1", "--holdout", "2", "--estimator", "none", "--no-progress",
                "--jobs", "1"]) == 0
    rows = list(csv.DictReader(open(out / "typecompare.csv")))
    assert [r["controller"] for r in rows] == ["tuned T2", "tuned T1", "paper T2", "paper T1 (exact counterpart)",
                                               "calibrated T2", "calibrated T1"]
    # the paper T1 row is the loop's own T1FLC on the paper preset, on seeds 1000-1001
    recs = simulate_many(SimConfig(controller="t1flc", preset="paper", estimator="none",
                                   process_noise_on="model"), [1000, 1001])
    assert float(rows[3]["mzsm"]) == pytest.approx(np.mean([summarize(r)["mzsm"] for r in recs]), abs=1e-12)
    assert (out / "typecompare.png").stat().st_size > 5000
