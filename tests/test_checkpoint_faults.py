"""Tuning checkpoints from another problem, and damaged fields (issue 23, defects 3 and 8).

A checkpoint carries the problem it belongs to (every setting that changes
the objective); a checkpoint of another problem is refused with the keys
that differ named, and every field is checked before it is used.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from t2biped.cli import main
from t2biped.errors import ParameterError
from t2biped.tuning import run as tune_run
from t2biped.tuning.objective import Objective
from t2biped.tuning.optimizer import load_checkpoint, optimize, problem_hash

BOUNDS = [(-1.0, 1.0)] * 3


def sphere(theta: np.ndarray) -> float:
    return float(np.sum((np.asarray(theta) - 0.3) ** 2))


PROBLEM = {"objective": "sphere", "centre": 0.3}


@pytest.fixture()
def checkpoint(tmp_path) -> Path:
    """A checkpoint after 2 of the 4 generations of a budget of 25 (N_P = 5)."""
    path = tmp_path / "c.ckpt.json"
    optimize(sphere, BOUNDS, 25, popsize=1, checkpoint=path, stop_after=2, problem=PROBLEM)
    return path


def _edit(path: Path, **fields) -> None:
    data = json.loads(path.read_text())
    data.update(fields)
    if "problem" in fields and "problem_hash" not in fields:
        data["problem_hash"] = problem_hash(data["problem"])
    path.write_text(json.dumps(data))


def _resume(path: Path, problem=PROBLEM):
    return optimize(sphere, BOUNDS, 25, popsize=1, checkpoint=path, problem=problem)


def test_resume_with_the_same_problem_matches_an_uninterrupted_run(checkpoint, tmp_path):
    full = optimize(sphere, BOUNDS, 25, popsize=1, checkpoint=tmp_path / "full.json", problem=PROBLEM)
    resumed = _resume(checkpoint)
    assert resumed.fun == full.fun and np.array_equal(resumed.x, full.x)
    assert resumed.history == full.history


def test_a_checkpoint_of_another_problem_is_refused_naming_the_keys(checkpoint):
    with pytest.raises(ParameterError, match=r"another tuning problem \(differs in centre, extra\)"):
        _resume(checkpoint, problem={"objective": "sphere", "centre": 0.4, "extra": 1})


@pytest.mark.parametrize("fields, message", [
    ({"settings": []}, "'settings' must be an object"),
    ({"problem": []}, "'problem' must be an object"),
    ({"generation": None}, "'generation' must be an integer >= 0"),
    ({"generation": -5}, "'generation' must be an integer >= 0"),
    ({"generation": 1.5}, "'generation' must be an integer >= 0"),
    ({"nfev": "15"}, "'nfev' must be an integer >= 0"),
    ({"rng_state": "abc"}, "'rng_state' must be a numpy bit-generator state"),
    ({"rng_state": {"bit_generator": "PCG64", "state": {"state": "x", "inc": 1}}}, "'rng_state' is not a valid"),
    ({"rng_state": {"bit_generator": "MT19937", "state": {}}}, "'rng_state' is of a 'MT19937' generator"),
    ({"history": [None]}, "'history' must be a list of numbers"),
    ({"history": [1.0]}, "'history' has 1 entries for generation 2"),
    ({"energies": [math.nan] * 5}, "'energies' must hold finite numbers only"),
    ({"energies": [1.0] * 4}, "checkpoint arrays do not match"),
    ({"best_fun": math.inf}, "'best_fun' must be a finite number"),
    ({"population": [[0.5, 0.5, 2.0]] * 5}, "scaled to \\[0, 1\\]"),
    ({"population": [[0.5, 0.5]] + [[0.5, 0.5, 0.5]] * 4}, "members of lengths"),
    ({"random_population_index": [0, 1, 9, 3, 4]}, "member indices"),
    ({"problem_hash": "0" * 64}, "'problem_hash' does not match"),
    ({"generation": 7, "history": [1.0] * 7}, "past the budget's 4 generations"),
    ({"nfev": 99}, "'nfev' is 99"),
    ({"version": 1}, "version-1 checkpoint"),
])
def test_every_checkpoint_field_is_checked(checkpoint, fields, message):
    _edit(checkpoint, **fields)
    with pytest.raises(ParameterError, match=message) as info:
        _resume(checkpoint)
    assert str(checkpoint) in str(info.value)


def test_a_deeply_nested_checkpoint_is_refused(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ParameterError, match="not a DE checkpoint"):
        load_checkpoint(path)


# --------------------------------------------------------------------------
# the CLI: a checkpoint copied from another `t2biped tune`
# --------------------------------------------------------------------------

@pytest.fixture()
def cheap_objective(monkeypatch):
    """The loop is replaced by a closed form (the checkpoint logic under test
    does not depend on what J computes); held-out evaluation likewise."""
    def evaluate(self, theta):
        theta = np.asarray(theta, dtype=float)
        return 0.0, float(-np.sum((theta - self.bounds.mean(axis=1)) ** 2))

    stats = {"tip_rate": 0.0, "tip_ci": (0.0, 0.5), "mzsm": 0.02, "mzsm_ci": (0.01, 0.03), "n": 2}
    monkeypatch.setattr(Objective, "evaluate", evaluate)
    monkeypatch.setattr(tune_run, "held_out", lambda *a, **k: stats)
    monkeypatch.setattr(tune_run, "held_out_named", lambda *a, **k: stats)


TUNE = ["tune", "--budget", "72", "--popsize", "1", "--seeds", "1", "--holdout", "2", "--no-progress",
        "--jobs", "1"]


@pytest.mark.parametrize("other, keys", [
    (["--noise", "none", "--estimator", "none", "--first-seed", "5"],
     ["holdout_seeds", "sim_config.estimator", "sim_config.measurement_noise", "sim_config.process_noise",
      "training_seeds"]),
    (["--model-error", "0.1"], ["model_error", "plant_model_error"]),
    (["--process-noise-on", "state"], ["sim_config.process_noise_on"]),
])
def test_tune_refuses_a_checkpoint_copied_from_another_problem(cheap_objective, tmp_path, capsys, other, keys):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    assert main([*TUNE, "--out", str(a)]) == 0
    shutil.copy(str(a) + ".ckpt.json", str(b) + ".ckpt.json")
    capsys.readouterr()
    assert main([*TUNE, *other, "--out", str(b)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "belongs to another tuning problem" in err
    named = err.split("differs in ", 1)[1].split(")", 1)[0].split(", ")
    assert named == keys
    assert not b.exists()  # no preset written under a false provenance
    # the same command as a's resumes from the copy and gives a's preset
    assert main([*TUNE, "--out", str(b)]) == 0
    assert b.read_text().replace("b.toml", "a.toml").replace('"b"', '"a"') == \
        a.read_text().replace("b.toml", "a.toml").replace('"b"', '"a"')
