"""compare-types on the preview walk: the objective's ordering, the Welch interval, the verdict, the held-out
walks against a direct loop, and tiny end-to-end runs (real: cells SimConfig refuses are skipped with its
reason; with the fuzzy walk stood in for: every cell that runs reports T1 vs T2 with 95 % intervals)."""

import copy
import csv
import dataclasses
import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.experiments.runner import Backend
from t2biped.experiments.typecompare_walk import DIFFERENCE, _held_out, run_walk_type_comparison, verdict, welch_ci
from t2biped.experiments.walk_preview_grid import SKIP_PREFIX, refusal
from t2biped.gaits.paper_step import GaitParams
from t2biped.loop.config import SimConfig
from t2biped.tuning.walk_objective import walk_score
from t2biped.walk.loop import preview_record

H = 0.05


def test_walk_score_is_lexicographic_steps_then_falls_then_margin():
    """Brute force over every outcome of n = 2 walks of S = 2 steps and a grid of margins: J orders them as
    (more steps walked, fewer falls, larger mean MZSM), ties only where all three tie."""
    n, S = 2, 2
    margins = [-2 * H, -H, -0.02, 0.0, 0.013, H]  # -2H clips to -H: ties with it
    outcomes = []
    for steps in itertools.product(range(S + 1), repeat=n):
        for fell in itertools.product((False, True), repeat=n):
            for m in margins:
                outcomes.append(((-sum(steps), sum(fell), -max(m, -H)), walk_score(steps, fell, m, S, H)))
    for (ka, ja), (kb, jb) in itertools.combinations(outcomes, 2):
        if ka < kb:
            assert ja < jb, (ka, kb)
        elif ka > kb:
            assert ja > jb, (ka, kb)
        else:
            assert ja == jb
    assert walk_score([S] * n, [False] * n, H, S, H) == 0.0  # the best walk scores 0
    assert walk_score([0] * n, [True] * n, -H, S, H) < 1 + 1 / (n * S)


def test_walk_score_refuses_bad_input():
    for bad in (([3], [False], 0.0, 2), ([1], [False, True], 0.0, 2), ([1], [False], math.nan, 2), ([], [], 0.0, 2),
                ([1], [False], 0.0, 0)):
        with pytest.raises(ParameterError):
            walk_score(*bad)


def test_welch_interval_against_scipy():
    from scipy.stats import ttest_ind

    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 0.5, 7), rng.normal(0.4, 1.3, 11)
    d, lo, hi = welch_ci(a, b)
    ci = ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    assert d == pytest.approx(a.mean() - b.mean(), abs=1e-14)
    assert (lo, hi) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert welch_ci([2, 2, 2], [1, 1]) == (1.0, 1.0, 1.0)  # constant samples: a zero-width interval
    assert all(math.isnan(v) for v in welch_ci([1.0], [1.0, 2.0])[1:])


def test_verdict():
    assert verdict((1.0, 0.2, 1.8), (0.0, -1.0, 1.0)) == "T2 better"
    assert verdict((-1.0, -1.8, -0.2), (0.01, 0.005, 0.02)) == "T1 better"
    assert verdict((0.0, 0.0, 0.0), (0.01, 0.005, 0.02)) == "T2 better (MZSM)"
    assert verdict((0.0, -1.0, 1.0), (-0.01, -0.02, -0.005)) == "T1 better (MZSM)"
    assert verdict((0.0, -1.0, 1.0), (0.0, -0.01, 0.01)) == "not resolved"


def _ctc(estimator):
    return {"controller": "ctc", "estimator": estimator, "process_noise": 1e-3, "measurement_noise": 1e-3,
            "plant": "rigid", "gait_name": "preview", "gait": {"steps": 1}}


def test_held_out_walks_equal_a_direct_loop():
    configs = {"raw": _ctc("none"), "srukf": _ctc("srukf")}
    seeds = [1000, 1001]
    runs = _held_out(configs, seeds, H, Backend(jobs=1), False)
    for name, config in configs.items():
        walks = [preview_record(SimConfig.from_dict(config), s).meta["walk"] for s in seeds]
        steps, fell, mzsm, failed = runs[name]
        assert steps.tolist() == [w["steps_walked"] for w in walks] and failed == 0
        assert fell.tolist() == [w["fell"] for w in walks]
        assert mzsm.tolist() == [w["mzsm"] for w in walks]


def test_tiny_compare_types_on_the_walk_skips_with_simconfigs_reason(tmp_path):
    """As it runs today: a cell is skipped exactly when SimConfig refuses it, with SimConfig's text."""
    from t2biped.cli import main as cli

    out = tmp_path / "tc"
    code = cli(["compare-types", "--gait", "preview", "--plants", "rigid", "--readings", "model",
                "--model-errors", "0", "--budget", "24", "--popsize", "1", "--seeds", "1", "--holdout", "2",
                "--steps", "1", "--out", str(out), "--jobs", "1", "--no-progress"])
    assert code == 0
    rows = list(csv.DictReader(open(out / "typecompare_walk.csv")))
    for error in ("0.0",):
        mine = [r for r in rows if r["model_error"] == error]
        base = {"estimator": "srukf", "preset": "calibrated", "process_noise": 1e-3, "measurement_noise": 1e-3,
                "process_noise_on": "model", "plant": "rigid", "model_error": float(error),
                "gait_name": "preview", "gait": {"steps": 1}}
        why = refusal({**base, "controller": "t2flc"}) or refusal({**base, "controller": "t1flc"})
        if why:
            assert [r["skipped"] for r in mine] == [why] and why.startswith(SKIP_PREFIX)
        else:
            _check_cell(mine)
    text = (out / "typecompare_walk.md").read_text()
    assert all(r["skipped"] in text for r in rows)


def _check_cell(rows):
    """T1 vs T2 with 95 % intervals: every controller's steps walked and MZSM intervals are finite and hold their
    mean, the rates' Wilson intervals hold theirs, and the difference row has a verdict."""
    names = [r["controller"] for r in rows]
    assert names[:2] == ["tuned T2", "tuned T1"] and names[-1] == DIFFERENCE
    for r in rows[:-1]:
        for key, lo, hi in (("steps_walked", "steps_ci_low", "steps_ci_high"), ("mzsm", "mzsm_ci_low", "mzsm_ci_high"),
                            ("walked_all", "walked_all_ci_low", "walked_all_ci_high"),
                            ("fall_rate", "fall_ci_low", "fall_ci_high")):
            assert float(r[lo]) <= float(r[key]) <= float(r[hi]), (r["controller"], key)
    d = rows[-1]
    assert float(d["steps_ci_low"]) <= float(d["steps_walked"]) <= float(d["steps_ci_high"])
    assert d["verdict"] in ("T2 better", "T1 better", "T2 better (MZSM)", "T1 better (MZSM)", "not resolved")


@pytest.fixture
def fuzzy_walk_stand_in(monkeypatch):
    """The fuzzy controllers on the walk stood in for, until they exist: SimConfig lets t1flc/t2flc through on
    the preview gait (everything else checked as before) and a walk is a closed-form function of the preset's
    theta: 2 steps when the first entry of theta is above the calibrated preset's, else 1 and a fall;
    MZSM 0.02 minus the distance to the calibrated theta / 100, plus 1e-4 per seed mod 3."""
    import t2biped.experiments.runs as runs
    import t2biped.sim as sim
    from t2biped.tuning.params import ParamSpace

    original = SimConfig.__post_init__

    def lenient(self):
        if self.gait_name == "preview" and self.controller in ("t1flc", "t2flc"):
            other = copy.copy(self)
            object.__setattr__(other, "controller", "ctc")
            return original(other)
        return original(self)

    def walk(config, seed):
        kind = config.controller[:2]
        space = ParamSpace("calibrated", kind=kind)
        theta, x0 = space.encode(config.preset), space.encode("calibrated")
        up = bool(theta[0] > x0[0])
        steps = int(config.gait.steps) if up else int(config.gait.steps) - 1
        mzsm = 0.02 - float(np.linalg.norm(theta - x0)) / 100 + 1e-4 * (seed % 3)
        walk = {"steps_walked": steps, "fell": not up, "mzsm": mzsm}
        return SimpleNamespace(meta={"walk": walk}, seed=seed)

    monkeypatch.setattr(SimConfig, "__post_init__", lenient)
    # every module that holds the loop's names (imported at its top) sees the stand-in
    import t2biped.tuning.objective as objective
    import t2biped.tuning.run as tuning_run
    import t2biped.tuning.walk_objective as walk_objective

    for module in (sim, walk_objective):
        monkeypatch.setattr(module, "simulate", lambda config, seed, **kw: walk(config, seed))
    for module in (sim, objective, tuning_run):
        monkeypatch.setattr(module, "simulate_many", lambda config, seeds, **kw: [walk(config, s) for s in seeds])
    monkeypatch.setattr(sim, "simulate_runs", lambda configs, seeds, **kw: [walk(c, s) for c, s in zip(configs, seeds)])
    monkeypatch.setattr(runs, "summary_from_record", lambda r: {"steps_walked": r.meta["walk"]["steps_walked"],
                                                                "walk": r.meta["walk"]})
    return walk


def test_compare_types_on_the_walk_end_to_end(tmp_path, fuzzy_walk_stand_in):
    """The tuner, the preset files and the held-out walks, with the stand-in walk: the model-error-0 cell runs
    (T1 vs T2 with intervals), the model-error cell is skipped with SimConfig's reason, the tuned presets
    beat or tie the template they started from (it is in the first population), and the tuned preset's file
    carries the walk objective's provenance."""
    from t2biped.fuzzy import load_preset

    result = run_walk_type_comparison(tmp_path, plants=["rigid"], readings=["model"], model_errors=[0.0, 0.1],
                                      steps=2, budget=24, popsize=1, train_seeds=2, holdout=3, log=lambda *_: None, template="calibrated",
                                      backend=Backend(jobs=1))  # in this process, where the stand-in is
    ran = [r for r in result.rows if r["model_error"] == 0.0]
    other = [r for r in result.rows if r["model_error"] == 0.1]
    _check_cell([{k: str(v) for k, v in r.items()} for r in ran])
    base = {"controller": "t2flc", "estimator": "srukf", "preset": "calibrated", "process_noise": 1e-3,
            "measurement_noise": 1e-3, "plant": "rigid", "model_error": 0.1, "gait_name": "preview",
            "gait": {"steps": 2}}
    why = refusal(base)  # model error on the walk: refused until it is built
    if why:
        assert [r["skipped"] for r in other] == [why] and why.startswith(SKIP_PREFIX)
    else:
        _check_cell([{k: str(v) for k, v in r.items()} for r in other])
    by = {r["controller"]: r for r in ran}
    for kind in ("T1", "T2"):
        assert by[f"tuned {kind}"]["steps_walked"] >= by[f"calibrated {kind}"]["steps_walked"] == 1.0
        prov = load_preset(tmp_path / by[f"tuned {kind}"]["preset_file"]).provenance
        assert "A steps missed, F falls" in prov["objective"] and "on the preview walk" in prov["objective"]
        assert prov["walk_steps"] == 2 and prov["train_mean_steps_walked"] >= 1.0
    text = (tmp_path / "typecompare_walk.md").read_text()
    assert f"Answer over the {1 if why else 2} cell(s) that ran" in text and f"{1 if why else 0} cell(s) skipped" in text


def test_a_candidate_lean_out_of_reach_scores_as_a_fall_not_a_crash(monkeypatch):
    """A lean that needs the hip out of the legs' reach raises ReachError from the plan (a user's preset is
    refused with it); a tuner's candidate that does is an infeasible point: 0 steps, a fall, MZSM -half sole."""
    import t2biped.tuning.walk_objective as walk_objective
    from t2biped.errors import ReachError
    from t2biped.gaits.preview import PreviewGaitParams, plan_preview_walk
    from t2biped.tuning.walk_objective import walk_outcomes

    with pytest.raises(ReachError, match="out of the legs' reach"):
        plan_preview_walk(PreviewGaitParams(steps=1), lean=lambda frames: np.full(len(frames["hip"]), 0.6))

    def unplannable(config, seed):
        plan_preview_walk(PreviewGaitParams(steps=1), lean=lambda frames: np.full(len(frames["hip"]), 0.6))

    monkeypatch.setattr(walk_objective, "simulate", unplannable)
    config = SimConfig.from_dict(_ctc("srukf") | {"controller": "t2flc", "preset": "walk"})
    steps, fell, mzsm = walk_outcomes(config, [0, 1])
    assert steps.tolist() == [0, 0] and fell.tolist() == [True, True]
    assert mzsm.tolist() == [-0.5 * config.biped.sole_length] * 2
