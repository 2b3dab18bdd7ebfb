"""Presets as data: the paper preset is Table 2 and Section 5 verbatim."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.fuzzy import T1FLC, T2FLC, available_presets, load_preset, preset_from_dict
from t2biped.fuzzy.preset import PRESET_DIR

# shared/paper/FACTS.md, Table 2 (rows y_ankle, columns y_hip US..UB).
TABLE2 = {
    "VB": ("US", "VS", "S", "B", "UB", "EB", "EB"),
    "B": ("US", "US", "S", "M", "VB", "UB", "EB"),
    "M": ("ES", "US", "VS", "M", "VB", "UB", "EB"),
    "S": ("ES", "US", "VS", "M", "B", "UB", "UB"),
    "VS": ("ES", "ES", "US", "S", "B", "VB", "UB"),
}
HIP = {
    "US": (0.027, 0.029), "VS": (0.044, 0.046), "S": (0.061, 0.063), "M": (0.078, 0.080),
    "B": (0.095, 0.097), "VB": (0.112, 0.114), "UB": (0.128, 0.130),
}
ANKLE = {
    "VS": (0.0, 0.002), "S": (0.048, 0.052), "M": (0.098, 0.102),
    "B": (0.148, 0.152), "VB": (0.198, 0.200),
}
TRUNK = {
    "ES": (-0.0728, -0.0708), "US": (-0.0593, -0.0573), "VS": (-0.0468, -0.0448),
    "S": (-0.0343, -0.0323), "M": (-0.0218, -0.0198), "B": (-0.0093, -0.0073),
    "VB": (0.0032, 0.0052), "UB": (0.0157, 0.0177), "EB": (0.0282, 0.0302),
}
HIP_COLS = ("US", "VS", "S", "M", "B", "VB", "UB")


def test_paper_preset_is_shipped():
    assert "paper" in available_presets()
    assert (PRESET_DIR / "paper.toml").is_file()


def test_paper_preset_reproduces_table2_cell_by_cell():
    p = load_preset("paper")
    assert p.hip.labels == HIP_COLS
    table = p.rule_table()
    assert set(table) == set(TABLE2)
    for ankle, row in TABLE2.items():
        for j, hip in enumerate(HIP_COLS):
            assert table[ankle][j] == row[j], (ankle, hip)
    # ... and the controllers compute with exactly that table: rule_table is
    # rebuilt from their internal rule -> set index arrays.
    for cls in (T2FLC, T1FLC):
        flc = cls.from_preset("paper")
        assert flc.n_rules == 35
        assert flc.rule_table == TABLE2
        assert sorted(flc.rules) == sorted(
            (h, a, TABLE2[a][j]) for a in TABLE2 for j, h in enumerate(HIP_COLS)
        )


def test_paper_preset_sets_are_verbatim():
    p = load_preset("paper")
    assert (p.hip.sigma, p.ankle.sigma, p.trunk.sigma) == (0.01, 0.02, 0.01)
    for var, truth in ((p.hip, HIP), (p.ankle, ANKLE), (p.trunk, TRUNK)):
        assert {lab: (m1, m2) for lab, m1, m2 in var.sets} == truth
    assert set(p.frames) == {"hip", "ankle", "trunk"}


def test_the_rule_table_in_the_file_is_what_the_code_uses():
    base = load_preset("paper").to_dict()
    edited = copy.deepcopy(base)
    edited["rules"]["M"][3] = "EB"  # hip M, ankle M: M -> EB
    flc0 = T2FLC.from_dict(base)
    flc1 = T2FLC.from_dict(edited)
    assert flc1.rule_table["M"][3] == "EB"
    # At the centre of that cell the output moves up, towards EB.
    y0, y1 = flc0(0.079, 0.1), flc1(0.079, 0.1)
    assert y1 > y0 + 0.01
    # Far from the cell nothing changes (its firing underflows to exactly 0).
    assert flc1(0.028, 5.0) == flc0(0.028, 5.0)


def test_name_path_json_and_dict_give_the_same_controller(tmp_path, rng):
    h = rng.uniform(0.02, 0.14, 50)
    a = rng.uniform(0.0, 0.2, 50)
    ref = T2FLC.from_preset("paper")(h, a)
    by_path = T2FLC.from_preset(PRESET_DIR / "paper.toml")(h, a)
    by_str_path = T2FLC.from_preset(str(PRESET_DIR / "paper.toml"))(h, a)
    d = load_preset("paper").to_dict()
    jpath = tmp_path / "mine.json"
    jpath.write_text(json.dumps(d))
    by_json = T2FLC.from_preset(jpath)
    assert by_json.preset.name == "paper"
    by_dict = T2FLC.from_dict(d)(h, a)
    for y in (by_path, by_str_path, by_json(h, a), by_dict):
        np.testing.assert_array_equal(y, ref)
    d.pop("name")
    assert preset_from_dict(d).name == "custom"
    jpath2 = tmp_path / "calibrated.json"
    jpath2.write_text(json.dumps(d))
    assert load_preset(jpath2).name == "calibrated"


def _broken(path, value):
    d = load_preset("paper").to_dict()
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("inputs", "hip", "sigma"), 0.0, r"inputs\.hip\.sigma must be >= 1e-06"),
        (("inputs", "hip", "sigma"), "0.01", r"inputs\.hip\.sigma must be a number"),
        (("inputs", "ankle", "universe"), [0.2, 0.0], r"inputs\.ankle\.universe must have lo < hi"),
        (("inputs", "hip", "sets", "M"), [0.08, 0.078], r"inputs\.hip\.sets\.M: m1 must be <= m2"),
        (("output", "trunk", "sets", "ES"), [0.0], r"output\.trunk\.sets\.ES must be a pair"),
        (("output", "trunk", "sets"), {}, r"output\.trunk\.sets must define at least one set"),
        (("rules", "M"), ["ES"] * 6, r"rules\.M must list 7 trunk labels"),
        (("rules", "VB"), ["US", "VS", "S", "B", "UB", "EB", "XX"], r"rules\.VB\[6\] \(hip UB\): 'XX'"),
        (("rules", "VS"), KeyError, r"rules: missing key\(s\) \['VS'\]"),
        (("rules", "UB"), ["ES"] * 7, r"rules: unknown key\(s\) \['UB'\]"),
        (("inputs", "knee"), {}, r"inputs: unknown key\(s\) \['knee'\]"),
        (("inputs", "hip", "mean"), 0.1, r"inputs\.hip: unknown key\(s\) \['mean'\]"),
        (("output",), KeyError, r"preset: missing key\(s\) \['output'\]"),
        (("description",), 3, r"description must be a string"),
    ],
)
def test_schema_errors_name_the_field(path, value, message):
    with pytest.raises(ParameterError, match=message):
        preset_from_dict(_broken(path, value))


def test_bad_sources(tmp_path):
    with pytest.raises(ParameterError, match="unknown preset 'nope'"):
        load_preset("nope")
    with pytest.raises(ParameterError, match="not found"):
        load_preset(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not toml")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_preset(bad)
    other = tmp_path / "preset.yaml"
    other.write_text("a: 1")
    with pytest.raises(ParameterError, match=r"\.toml or \.json"):
        load_preset(other)
    broken = tmp_path / "broken.toml"
    broken.write_text((PRESET_DIR / "paper.toml").read_text().replace("sigma = 0.02", "sigma = -0.02"))
    with pytest.raises(ParameterError, match=r"broken\.toml: inputs\.ankle\.sigma must be >= 1e-06"):
        T2FLC.from_preset(broken)
    with pytest.raises(ParameterError, match="preset must be"):
        load_preset(42)
