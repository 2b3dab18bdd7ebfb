"""Hostile files and values: presets, run files, --steps (issue 23, defects 9-13).

Every file is built inside the test. Each case must end with a clear
message naming what is wrong, exit status 2 and no traceback, and must
not allocate what the file claims (a run file declaring 96 TB).
"""

from __future__ import annotations

import io
import json
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from t2biped.cli import main
from t2biped.errors import ParameterError
from t2biped.fuzzy.preset import MAX_PRESET_BYTES, PRESET_DIR, load_preset
from t2biped.records.run_files import RunFileError, load_run, read_header, save_run

CALIBRATED = (PRESET_DIR / "calibrated.toml").read_text()


def _usage_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _preset(tmp_path: Path, text: str, name: str = "hostile.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------
# presets (9, 10)
# --------------------------------------------------------------------------

@pytest.mark.parametrize("sigma", ["5e-324", "1e-7", "0.0", "-0.01"])
def test_a_preset_sigma_below_a_micrometre_is_refused_before_any_run(tmp_path, capsys, sigma):
    text = CALIBRATED.replace("sigma = 0.01", f"sigma = {sigma}", 1)
    assert text != CALIBRATED
    path = _preset(tmp_path, text)
    out = tmp_path / "run.npz"
    assert main(["run", "--preset", str(path), "--noise", "none", "--out", str(out)]) == 2
    line = _usage_error(capsys)
    assert str(path) in line and "sigma must be >= 1e-06" in line
    assert not out.exists()


def test_a_sigma_of_one_micrometre_is_accepted():
    text = CALIBRATED.replace("sigma = 0.01", "sigma = 1e-6", 1)
    import tomllib

    from t2biped.fuzzy.preset import preset_from_dict

    preset = preset_from_dict(tomllib.loads(text))
    assert min(v.sigma for v in (preset.hip, preset.ankle, preset.trunk)) == 1e-6


def test_a_set_of_infinite_width_is_refused(tmp_path):
    data = json.loads(json.dumps(load_preset("calibrated").to_dict()))
    label = next(iter(data["inputs"]["hip"]["sets"]))
    data["inputs"]["hip"]["sets"][label] = [-1.5e308, 1.5e308]
    path = tmp_path / "wide.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ParameterError, match=rf"wide\.json: inputs\.hip\.sets\.{label}: the width m2 - m1 "
                                             "must be finite"):
        load_preset(path)


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_a_preset_nested_5000_deep_is_refused_without_recursion(tmp_path, capsys, suffix):
    body = "[" * 5000 + "]" * 5000
    text = f"x = {body}\n" if suffix == ".toml" else f'{{"x": {body}}}'
    path = _preset(tmp_path, text, "deep" + suffix)
    with pytest.raises(ParameterError, match=r"deep\.(toml|json): nested 500[01] deep"):
        load_preset(path)
    if suffix == ".toml":
        assert main(["run", "--preset", str(path), "--out", str(tmp_path / "r.npz")]) == 2
        assert "nested 5000 deep" in _usage_error(capsys)


def test_brackets_inside_strings_and_comments_do_not_count(tmp_path):
    text = CALIBRATED.replace('name = "calibrated"', 'name = "calibrated [[[[" # ' + "[" * 100, 1)
    text += "\n# " + "{" * 1000 + "\n"
    path = _preset(tmp_path, text, "quoted.toml")
    assert load_preset(path).name.startswith("calibrated")


def test_a_preset_file_larger_than_the_limit_is_refused_unread(tmp_path):
    path = _preset(tmp_path, CALIBRATED + "#" * MAX_PRESET_BYTES, "big.toml")
    with pytest.raises(ParameterError, match=r"big\.toml: larger than"):
        load_preset(path)


# --------------------------------------------------------------------------
# run files (11, 12)
# --------------------------------------------------------------------------

def _npy_member(shape: tuple[int, ...], dtype: str = "<f8", data: bytes = b"") -> bytes:
    """A .npy member whose header declares ``shape`` (and holds ``data``)."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue() + data


def _header_member(text: str) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.frombuffer(text.encode(), dtype=np.uint8))
    return buf.getvalue()


def _run_file(tmp_path: Path, members: dict[str, bytes], name: str = "bomb.npz") -> Path:
    path = tmp_path / name
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for member, data in members.items():
            zf.writestr(member + ".npy", data)
    return path


def _valid_header(shapes: dict[str, list[int]]) -> str:
    return json.dumps({"format": "t2biped-run", "schema_version": 2, "config": {}, "seed": 0, "meta": {},
                       "arrays": [{"name": k, "shape": v, "dtype": "float64"} for k, v in shapes.items()]})


def test_a_run_file_declaring_a_96_terabyte_array_is_refused_before_allocation(tmp_path, capsys):
    n = 10**12
    path = _run_file(tmp_path, {
        "__header__": _header_member(_valid_header({"x_true": [n, 12]})),
        "x_true": _npy_member((n, 12), data=b"\0" * 96),
    })
    t0 = time.perf_counter()
    with pytest.raises(RunFileError, match=r"array 'x_true' declares shape \(1000000000000, 12\) "
                                           r"\(87\.3 TiB\), more than the 1000000 samples"):
        load_run(path)
    with pytest.raises(RunFileError, match="declares shape"):
        read_header(path)  # the header alone is not read from a file that lies about its arrays
    assert time.perf_counter() - t0 < 2
    html = tmp_path / "r.html"
    assert main(["replay", "--html", str(html), str(path)]) == 2
    line = _usage_error(capsys)
    assert str(path) in line and "not allocated" in line
    assert not html.exists()


@pytest.mark.parametrize("member, shape, message", [
    ("flc_inputs", (10, 10**6), "values per sample, more than 4096"),
    ("__header__", (10**9,), "not a header of at most 16.0 MiB"),
])
def test_other_oversized_declarations_are_refused(tmp_path, member, shape, message):
    members = {"__header__": _header_member(_valid_header({}))}
    members[member] = _npy_member(shape, "|u1" if member == "__header__" else "<f8")
    with pytest.raises(RunFileError, match=message):
        load_run(_run_file(tmp_path, members))


def test_arrays_that_together_exceed_the_record_limit_are_refused(tmp_path):
    from t2biped.records.run_files import MAX_RECORD_BYTES, MAX_SAMPLES

    rows = MAX_SAMPLES
    per = rows * 300 * 8  # 2.4 GB, each under the row caps
    assert per > MAX_RECORD_BYTES
    members = {"__header__": _header_member(_valid_header({})), "a": _npy_member((rows, 300))}
    with pytest.raises(RunFileError, match="more than a run record's limit"):
        load_run(_run_file(tmp_path, members))


def test_a_run_file_header_nested_100000_deep_is_refused(tmp_path, capsys):
    path = _run_file(tmp_path, {"__header__": _header_member("[" * 100_000 + "]" * 100_000)})
    with pytest.raises(RunFileError, match="header is nested 100000 deep"):
        load_run(path)
    assert main(["replay", "--html", str(tmp_path / "r.html"), str(path)]) == 2
    assert "nested 100000 deep" in _usage_error(capsys)


def test_a_npy_member_header_nested_deep_is_refused(tmp_path):
    deep = b"{'descr': '<f8', 'fortran_order': False, 'shape': " + b"(" * 4000 + b")" * 4000 + b"}"
    magic = b"\x93NUMPY\x01\x00" + len(deep + b"\n").to_bytes(2, "little") + deep + b"\n"
    path = _run_file(tmp_path, {"__header__": _header_member(_valid_header({})), "x": magic})
    with pytest.raises(RunFileError, match="'x'"):
        load_run(path)


def test_a_genuine_run_file_still_loads(tmp_path):
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig, simulate

    record = simulate(SimConfig(controller="ctc", estimator="none", process_noise=0.0,
                                measurement_noise=0.0, gait=GaitParams()), 0)
    path = save_run(record, tmp_path / "ok.npz")
    again = load_run(path)
    assert again.n_samples == record.n_samples
    assert np.array_equal(again.x_true, record.x_true)


# --------------------------------------------------------------------------
# --steps (13)
# --------------------------------------------------------------------------

@pytest.mark.parametrize("command", [["run", "--out", "r.npz"], ["walk", "--out", "w"],
                                     ["table3", "--out", "t"]])
def test_steps_beyond_the_cap_is_a_usage_error_not_a_memory_error(tmp_path, capsys, command, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main([*command, "--steps", "1000000000"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "argument --steps: must be an integer from 1 to 1000" in err.strip().splitlines()[-1]
    assert list(tmp_path.iterdir()) == []


def test_gait_params_refuse_more_steps_than_the_cap():
    from t2biped.gaits.paper_step import GaitParams

    with pytest.raises(ParameterError, match="GaitParams.steps must be at most 1000"):
        GaitParams(steps=10**9)
    with pytest.raises(ParameterError, match="more than 1000000"):
        GaitParams(steps=1000, step_time=1.0, dt=1e-4)
