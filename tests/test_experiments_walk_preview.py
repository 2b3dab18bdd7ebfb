"""The walk grid on the preview gait: its rows against a direct loop over preview_record, Wilson intervals
against the closed form, skipped configurations with SimConfig's reason, resume through the store."""

import csv
import json
import math
from statistics import NormalDist

import numpy as np
import pytest

from t2biped.cli import main as cli
from t2biped.errors import ParameterError
from t2biped.experiments.runner import Backend
from t2biped.experiments.walk import run_walk
from t2biped.experiments.walk_preview_grid import SKIP_PREFIX, fall_cause_kind, refusal, resolve_presets
from t2biped.gaits.paper_step import GaitParams
from t2biped.loop.config import SimConfig
from t2biped.walk.loop import preview_record

NOISE, STEPS, SEEDS = 1e-3, 2, (0, 1)


def _grid(**kw):
    args = dict(steps=STEPS, noise=NOISE, gait="preview", controllers=["ctc"], estimators=["none", "srukf"],
                plants=["rigid"], readings=["model"], store=False, progress=False, backend=Backend(jobs=1))
    args.update(kw)
    return run_walk(len(SEEDS), **args)


@pytest.fixture(scope="module")
def serial():
    return _grid()


def _direct(estimator):
    """The same cell by hand: one preview_record per seed."""
    config = SimConfig(controller="ctc", estimator=estimator, process_noise=NOISE, measurement_noise=NOISE,
                       plant="rigid", gait_name="preview", gait=GaitParams(steps=STEPS))
    return [preview_record(config, s).meta["walk"] for s in SEEDS]


def test_grid_rows_equal_a_direct_loop_over_preview_record(serial):
    rows = {r["configuration"]: r for r in serial.rows}
    assert sorted(rows) == ["ctc", "ctc+srukf"]
    for label, estimator in (("ctc", "none"), ("ctc+srukf", "srukf")):
        row, walks = rows[label], _direct(estimator)
        walked = [w["steps_walked"] for w in walks]
        assert row["n_ok"] == 2 and row["steps_walked_mean"] == np.mean(walked)
        assert row["survival"] == [np.mean([w >= s for w in walked]) for s in range(STEPS + 1)]
        assert row["mzsm_mean_m"] == np.mean([w["mzsm"] for w in walks])
        assert row["min_margin_m"] == min(w["min_margin"] for w in walks)
        assert row["falls"] == sum(w["fell"] for w in walks)
        assert row["walked_all"] == sum(w == STEPS for w in walked)
        if estimator == "none":
            assert math.isnan(row["nees_mean"])
        else:
            assert row["nees_mean"] == np.mean([w["nees_mean"] for w in walks])
            assert row["nees_in_band"] == np.mean([w["nees_in_band"] for w in walks])


def test_grid_same_numbers_in_parallel(serial):
    parallel = _grid(backend=Backend(jobs=2))
    for a, b in zip(serial.rows, parallel.rows):
        assert json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


def _wilson(k, n, level=0.95):
    """Wilson score interval, written out from its definition (Wilson 1927) with the stdlib's normal quantile."""
    z = NormalDist().inv_cdf(0.5 + level / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def test_survival_and_walked_all_carry_wilson_intervals(serial):
    for row in serial.rows:
        walked_counts = [round(s * row["n_ok"]) for s in row["survival"]]
        for k, lo, hi in zip(walked_counts, row["survival_ci_low"], row["survival_ci_high"]):
            assert (lo, hi) == pytest.approx(_wilson(k, row["n_ok"]), abs=1e-12)
        assert (row["completed_ci_low"], row["completed_ci_high"]) == pytest.approx(
            _wilson(walked_counts[-1], row["n_ok"]), abs=1e-12)
    # and one value against the literature: 0 of 20 gives [0, 0.161]
    assert _wilson(0, 20)[1] == pytest.approx(0.1611, abs=1e-4)


def _refused_reading():
    """A reading SimConfig refuses with the noise on the preview gait (there is one while the plant's noise
    readings on the walk are not all built), or None."""
    for reading in ("state", "torque"):
        try:
            SimConfig(controller="ctc", estimator="none", process_noise=NOISE, measurement_noise=NOISE,
                      process_noise_on=reading, gait_name="preview")
        except ParameterError as exc:
            return reading, str(exc)
    return None


def test_a_refused_configuration_is_skipped_with_its_reason(tmp_path, capsys):
    refused = _refused_reading()
    if refused is None:
        pytest.skip("SimConfig takes every noise reading on the preview gait")
    reading, text = refused
    out = tmp_path / "walk"
    code = cli(["walk", "--gait", "preview", "--seeds", "1", "--steps", "1", "--plants", "rigid",
                "--controllers", "ctc", "--estimators", "none", "--readings", f"model,{reading}",
                "--out", str(out), "--jobs", "1", "--no-progress"])
    assert code == 0
    rows = {r["reading"]: r for r in csv.DictReader(open(out / "walk.csv"))}
    assert rows[reading]["skipped"] == SKIP_PREFIX + text and rows[reading]["n_runs"] == "0"
    assert rows["model"]["skipped"] == "" and rows["model"]["n_ok"] == "1"
    assert SKIP_PREFIX + text in capsys.readouterr().out
    assert SKIP_PREFIX + text in (out / "walk.md").read_text()


def test_refusal_is_simconfigs_text():
    config = {"controller": "ctc", "estimator": "none", "gait_name": "preview", "plant": "rigid",
              "process_noise": 0.0, "measurement_noise": 0.0}
    assert refusal(config) is None
    with pytest.raises(ParameterError) as exc:
        SimConfig.from_dict({**config, "n_particles": 1})
    assert refusal({**config, "n_particles": 1}) == SKIP_PREFIX + str(exc.value)


def test_resume_takes_every_run_from_the_store(tmp_path):
    first = _grid(out_dir=tmp_path, store=True)
    again = _grid(out_dir=tmp_path, store=True, resume=True)
    assert first.grid.n_from_store == 0 and again.grid.n_from_store == len(again.grid.results) == 4
    for a, b in zip(first.rows, again.rows):
        assert {k: v for k, v in a.items() if k != "deduplicated"} == \
            {k: v for k, v in b.items() if k != "deduplicated"}


def test_noise_none_walks_the_true_state(tmp_path):
    result = _grid(noise=0.0, estimators=["none"])
    (row,) = result.rows
    assert row["noise"] == 0.0 and row["walked_all"] == 2 and row["falls"] == 0 and row["deduplicated"]


def test_fall_causes_group_without_their_numbers():
    assert fall_cause_kind("stance foot's CoP -0.0448 m outside its sole [-0.0300, 0.0700]") == \
        fall_cause_kind("stance foot's CoP 0.0712 m outside its sole [-0.0300, 0.0700]") == \
        "stance foot's CoP outside its sole"
    assert fall_cause_kind("swing foot pulls on the floor (F_z = -3.2 N)") == "swing foot pulls on the floor"
    assert fall_cause_kind("stance foot tipped or hip collapsed (MuJoCo fall criterion)") == \
        "stance foot tipped or hip collapsed (MuJoCo fall criterion)"
    assert fall_cause_kind("") == "unnamed"


def test_walk_preset_falls_back_to_calibrated_with_a_note():
    from t2biped.choices import PRESETS

    presets, note = resolve_presets(None)
    if "walk" in PRESETS:
        assert presets == ["walk"] and note == ""
    else:
        assert presets == ["calibrated"] and "'walk'" in note
    assert resolve_presets(["paper"]) == (["paper"], "")


def test_bad_controller_list_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli(["walk", "--gait", "preview", "--controllers", "ctc,nope", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "--controllers" in capsys.readouterr().err
