"""Writing presets (with provenance) and loading them back by path."""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.errors import ParameterError, PathError
from t2biped.fuzzy import T1FLC, T2FLC, load_preset, preset_to_toml, write_preset
from t2biped.fuzzy.preset import PRESET_DIR, FuzzyPreset
from t2biped.sim import SimConfig
from t2biped.tuning.objective import Objective
from t2biped.tuning.optimizer import optimize
from t2biped.tuning.params import ParamSpace
from t2biped.tuning.provenance import tuned_preset, write_tuned_preset

QUIET = SimConfig(controller="t2flc", estimator="none", preset="calibrated", process_noise=0.0,
                  measurement_noise=0.0)
GRID = np.meshgrid(np.linspace(-0.05, 0.09, 9), np.linspace(-0.12, 0.12, 9))


@pytest.mark.parametrize("name", ["paper", "calibrated"])
def test_write_then_load_gives_the_same_preset(tmp_path, name):
    p = load_preset(name)
    path = write_preset(p, tmp_path / f"{name}-copy.toml")
    back = load_preset(path)
    assert (back.hip, back.ankle, back.trunk, back.rules) == (p.hip, p.ankle, p.trunk, p.rules)
    assert back.name == p.name and back.description == p.description and dict(back.frames) == dict(p.frames)
    for cls in (T2FLC, T1FLC):
        np.testing.assert_array_equal(cls.from_preset(str(path))(*GRID), cls.from_preset(name)(*GRID))


def test_awkward_floats_and_strings_round_trip_exactly(tmp_path):
    space = ParamSpace("calibrated", widths="per_set")
    theta = space.encode("calibrated") + np.random.default_rng(1).uniform(-1e-3, 1e-3, space.size) * 0.1
    p = space.decode(theta, name="odd", description='quote " backslash \\ tab \t newline \n é \x01 \x7f')
    prov = {"text": 'a "b" \\c\n', "n": 3, "x": 1e-300, "flag": True, "xs": [0.1, 2, "s"],
            "infinite": float("inf")}
    p = FuzzyPreset(name=p.name, description=p.description, hip=p.hip, ankle=p.ankle, trunk=p.trunk,
                    rules=p.rules, frames=p.frames, provenance=prov)
    path = write_preset(p, tmp_path / "odd.toml", header="line one\nline two")
    assert path.read_text(encoding="utf-8").startswith("# line one\n# line two\n")
    back = T2FLC.from_preset(path).preset
    assert back == p                      # every set bit for bit, the strings and the provenance
    assert back.to_dict()["provenance"] == prov


def test_provenance_in_the_schema():
    d = load_preset("paper").to_dict()
    assert "provenance" not in d          # unchanged for presets without one
    d["provenance"] = {"seed": 3}
    assert load_preset(d).provenance == {"seed": 3}
    d["provenance"] = {"seed": {"nested": 1}}
    with pytest.raises(ParameterError, match=r"provenance\.seed must be a string, number, bool or a list"):
        load_preset(d)
    d["provenance"] = [1]
    with pytest.raises(ParameterError, match="provenance must be a table"):
        load_preset(d)


def test_bad_paths_and_files_name_the_file(tmp_path):
    for cls in (T2FLC, T1FLC):
        with pytest.raises(ParameterError, match=r"preset file not found: .*missing\.toml"):
            cls.from_preset(str(tmp_path / "missing.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_text("[inputs.hip\nsigma = ")
    with pytest.raises(ParameterError, match=r"bad\.toml: invalid TOML"):
        T2FLC.from_preset(bad)
    incomplete = tmp_path / "incomplete.toml"
    incomplete.write_text(preset_to_toml("paper").replace("[rules]", "[rulez]"))
    with pytest.raises(ParameterError, match=r"incomplete\.toml: preset: missing key\(s\) \['rules'\]"):
        T1FLC.from_preset(str(incomplete))
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(ParameterError, match=r"dir\.toml is a directory"):
        T2FLC.from_preset(tmp_path / "dir.toml")
    with pytest.raises(ParameterError, match=r"must end in \.toml, got 'x\.json'"):
        write_preset(load_preset("paper"), tmp_path / "x.json")
    with pytest.raises(PathError, match="does not exist"):
        write_preset(load_preset("paper"), tmp_path / "no" / "x.toml")
    # Shipped names still work beside paths.
    assert T2FLC.from_preset("calibrated").preset == load_preset(PRESET_DIR / "calibrated.toml")


def _tune(tmp_path, name):
    obj = Objective(QUIET, (0,), kind="t2")
    res = optimize(obj, obj.bounds, budget=24, seed=5, popsize=1, x0=obj.space.encode("calibrated"))
    return obj, res, write_tuned_preset(tmp_path / name, obj, res)


def test_tuned_preset_file_is_reproducible_and_records_its_provenance(tmp_path):
    obj, res, a = _tune(tmp_path, "a.toml")
    _, _, b = _tune(tmp_path, "b.toml")
    assert a.read_bytes() == b.read_bytes()
    p = T2FLC.from_preset(a).preset
    prov = p.provenance
    assert prov["training_seeds"] == [0] and prov["optimizer_seed"] == 5
    assert prov["budget"] == 24 and prov["nfev"] == 24 and prov["population_size"] == 12
    assert prov["noise_reading"] == "model" and prov["estimator"] == "none"
    assert prov["model_error"] == 0.0 and prov["project"].startswith("t2biped ")
    assert prov["theta"] == res.x.tolist() and prov["theta_names"] == obj.space.names
    assert prov["best_score"] == res.fun
    # The recorded training numbers are the file's controller's.
    tip, mzsm = obj.evaluate(obj.space.encode(p))
    assert (prov["train_tip_rate"], prov["train_mean_mzsm"]) == pytest.approx((tip, mzsm), rel=1e-9)
    # x0 (calibrated) was in the population: the result is no worse.
    assert res.fun <= obj(obj.space.encode("calibrated")) + 1e-12  # rounding of the FLC build
    # The in-memory preset equals the file's.
    mem = tuned_preset(obj, res, provenance=prov)
    assert (mem.hip, mem.ankle, mem.trunk) == (p.hip, p.ankle, p.trunk)
