"""Run records and their files: round trip, atomic writes, every way a file can be bad."""

from __future__ import annotations

import json
import os
import pickle
import zipfile

import numpy as np
import pytest

import t2biped.records.run_files as rio
from t2biped.errors import T2BipedError
from t2biped.records.run_files import (
    HEADER_KEY, REQUIRED_ARRAYS, SCHEMA_VERSION, RunFileError, RunRecord, RunRecordError,
    load_run, read_header, record_differences, records_equal, save_run,
)

N = 7


def make_arrays(rng: np.random.Generator, n: int = N) -> dict[str, np.ndarray]:
    """Random but valid arrays of every required name, plus a few extras."""
    rows = {"t": (), "x_true": (12,), "y_meas": (12,), "x_est": (12,), "x_prior": (12,),
            "x_ref": (12,), "tau": (6,), "zmp_true": (2,), "zmp_believed": (2,), "margin": ()}
    assert set(rows) == set(REQUIRED_ARRAYS)
    arrays = {name: rng.normal(size=(n,) + shape) for name, shape in rows.items()}
    arrays["t"] = 0.005 * np.arange(n)
    # Extras: other dtypes, and a NaN (allowed outside the required arrays).
    arrays["a_true"] = rng.normal(size=(n, 6)).astype(np.float32)
    arrays["phase"] = np.arange(n, dtype=np.int32) % 2
    flc = rng.normal(size=(n, 2))
    if n:
        flc[0, 1] = np.nan
    arrays["flc_inputs"] = flc
    return arrays


def make_record(rng: np.random.Generator, n: int = N, **kw) -> RunRecord:
    config = {"kp": 100.0, "gait": {"step_length": 0.06, "profile": "cubic"},
              "noise": {"w": 1e-3, "v": (1e-4, 2e-4)}, "estimator": "srukf", "n_steps": 3}
    meta = {"heel_x": -0.03, "toe_x": 0.07, "mzsm": 0.0213, "versions": {"numpy": np.__version__}}
    return RunRecord(make_arrays(rng, n), kw.pop("config", config), kw.pop("seed", 42),
                     kw.pop("meta", meta))


def write_raw(path, header: dict | bytes | None, arrays: dict[str, np.ndarray]) -> None:
    """An .npz written by hand, bypassing save_run, to forge bad files."""
    members = dict(arrays)
    if header is not None:
        raw = header if isinstance(header, bytes) else json.dumps(header).encode()
        members[HEADER_KEY] = np.frombuffer(raw, dtype=np.uint8)
    np.savez_compressed(path, **members)


def good_header(record: RunRecord) -> dict:
    return rio._header(record)


# ---------------------------------------------------------------------------
# round trip
# ---------------------------------------------------------------------------

def test_round_trip_is_bit_identical(tmp_path, rng):
    record = make_record(rng)
    written = save_run(record, tmp_path / "run.npz")
    assert written == tmp_path / "run.npz"
    loaded = load_run(written)
    assert loaded.names == record.names
    for name in record.names:
        a, b = record[name], loaded[name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name
        assert np.array_equal(a, b, equal_nan=True), name
    assert loaded.config == record.config
    assert loaded.seed == record.seed == 42
    assert loaded.meta == record.meta
    assert records_equal(record, loaded, compare_meta=True)
    # A run file is a plain .npz: numpy alone can read it, without pickle.
    with np.load(written, allow_pickle=False) as npz:
        assert set(npz.files) == set(record.names) | {HEADER_KEY}


def test_config_is_normalized_to_json_at_construction(rng):
    record = make_record(rng, config={"v": (1, 2), "arr": np.array([0.5, 1.5]),
                                      "k": np.int64(3), "x": np.float32(0.25), "b": np.bool_(True)})
    assert record.config == {"v": [1, 2], "arr": [0.5, 1.5], "k": 3, "x": 0.25, "b": True}
    assert type(record.config["k"]) is int and type(record.config["b"]) is bool


def test_suffix_is_appended_and_load_accepts_the_typed_name(tmp_path, rng):
    record = make_record(rng)
    written = save_run(record, tmp_path / "run1")
    assert written == tmp_path / "run1.npz" and written.is_file()
    assert not (tmp_path / "run1").exists()
    assert records_equal(load_run(tmp_path / "run1"), record)
    assert records_equal(load_run(str(written)), record)


def test_overwrite_replaces_and_respects_umask(tmp_path, rng):
    first, second = make_record(rng, seed=1), make_record(rng, seed=2)
    path = tmp_path / "run.npz"
    old = os.umask(0o022)
    try:
        save_run(first, path)
        save_run(second, path)
    finally:
        os.umask(old)
    assert load_run(path).seed == 2
    # NamedTemporaryFile creates 0600; the renamed file must get the umask's mode.
    assert path.stat().st_mode & 0o777 == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_read_header_without_arrays(tmp_path, rng):
    record = make_record(rng)
    path = save_run(record, tmp_path / "r.npz")
    header = read_header(path)
    assert header["format"] == "t2biped-run" and header["schema_version"] == SCHEMA_VERSION
    assert header["config"] == record.config and header["seed"] == 42
    shapes = {e["name"]: tuple(e["shape"]) for e in header["arrays"]}
    assert shapes["x_true"] == (N, 12) and shapes["tau"] == (N, 6) and shapes["t"] == (N,)
    assert header["writer"]["numpy"] == np.__version__


# ---------------------------------------------------------------------------
# the record object
# ---------------------------------------------------------------------------

def test_record_access(rng):
    record = make_record(rng)
    assert record.n_samples == N
    assert record.x_true is record["x_true"]
    assert "tau" in record and "nope" not in record
    assert set(record.extras) == {"a_true", "phase", "flc_inputs", "step_index", "stance_ankle_x"}
    assert np.all(record["step_index"] == 0) and np.all(record["stance_ankle_x"] == 0)  # one step, filled in
    with pytest.raises(AttributeError, match="no attribute or array 'nope'"):
        record.nope
    with pytest.raises(KeyError, match="nope"):
        record["nope"]
    assert "x_true" in dir(record)
    assert "n_samples=7" in repr(record)


def test_record_copies_and_is_read_only(rng):
    arrays = make_arrays(rng)
    record = RunRecord(arrays, {}, 0)
    arrays["x_true"][0, 0] = 1e9  # the simulator keeps writing its buffer
    assert record.x_true[0, 0] != 1e9
    with pytest.raises(ValueError):
        record.x_true[0, 0] = 0.0
    with pytest.raises(TypeError):
        record.arrays["x_true"] = np.zeros((N, 12))


def test_integer_required_arrays_become_float(rng):
    arrays = make_arrays(rng)
    arrays["tau"] = np.ones((N, 6), dtype=np.int64)
    assert RunRecord(arrays, {}, 0).tau.dtype == np.float64


def test_pickle_round_trip(rng):
    # Monte Carlo workers send records back through pickle.
    record = make_record(rng)
    again = pickle.loads(pickle.dumps(record))
    assert records_equal(record, again, compare_meta=True)
    assert not again.x_true.flags.writeable


# ---------------------------------------------------------------------------
# validation at construction
# ---------------------------------------------------------------------------

def test_nan_in_required_array_is_named(rng):
    arrays = make_arrays(rng)
    arrays["x_est"][3, 4] = np.nan
    with pytest.raises(RunRecordError, match=r"'x_est'.*1 non-finite.*nan.*\(3, 4\)"):
        RunRecord(arrays, {}, 0)
    arrays = make_arrays(rng)
    arrays["margin"][2] = -np.inf
    with pytest.raises(ValueError, match=r"'margin'.*-inf.*index 2"):
        RunRecord(arrays, {}, 0)


def test_missing_required_array_is_named(rng):
    arrays = make_arrays(rng)
    del arrays["zmp_believed"]
    with pytest.raises(RunRecordError, match="missing required array.*zmp_believed"):
        RunRecord(arrays, {}, 0)


@pytest.mark.parametrize("name, value, pattern", [
    ("x_true", np.zeros((N, 14)), r"'x_true' has shape \(7, 14\), expected \(N, 12\)"),
    ("tau", np.zeros(N), r"'tau' has shape \(7,\), expected \(N, 6\)"),
    ("t", np.zeros((N, 1)), r"'t' has shape \(7, 1\), expected \(N,\)"),
    ("zmp_true", np.zeros((N + 1, 2)), r"'zmp_true' has 8 rows but t has 7"),
    ("a_true", np.zeros((N - 1, 6)), r"'a_true' has 6 rows but t has 7"),
    ("margin", np.array(["a"] * N), r"'margin' must hold real floats"),
    ("flc_inputs", np.array([object()] * N), r"'flc_inputs' has object dtype"),
    ("scalar_extra", np.float64(1.0), r"'scalar_extra' is a scalar"),
    ("bad-name", np.zeros(N), r"'bad-name' is not a plain identifier"),
    ("config", np.zeros(N), r"'config' is reserved"),
    ("n_samples", np.zeros(N), r"'n_samples' is reserved"),
])
def test_bad_arrays_are_named(rng, name, value, pattern):
    arrays = make_arrays(rng)
    arrays[name] = value
    with pytest.raises(RunRecordError, match=pattern):
        RunRecord(arrays, {}, 0)


def test_time_must_increase_and_samples_exist(rng):
    arrays = make_arrays(rng)
    arrays["t"][4] = arrays["t"][3]
    with pytest.raises(RunRecordError, match=r"strictly increasing.*t\[4\]"):
        RunRecord(arrays, {}, 0)
    with pytest.raises(RunRecordError, match="no samples"):
        RunRecord(make_arrays(rng, n=0), {}, 0)
    assert RunRecord(make_arrays(rng, n=1), {}, 0).n_samples == 1


@pytest.mark.parametrize("config, pattern", [
    ({"gain": object()}, r"config\['gain'\] is a object"),
    ({"gain": float("nan")}, r"config\['gain'\] is nan"),
    ({"gains": [1.0, {"kv": np.inf}]}, r"config\['gains'\]\[1\]\['kv'\] is inf"),
    ({1: "x"}, r"config has key 1 of type int"),
    ([("kp", 1.0)], r"config must be a dict, got list"),
])
def test_non_json_config_is_refused(rng, config, pattern):
    with pytest.raises(RunRecordError, match=pattern):
        RunRecord(make_arrays(rng), config, 0)


def test_non_json_meta_is_refused(rng):
    with pytest.raises(RunRecordError, match=r"meta\['when'\] is a"):
        RunRecord(make_arrays(rng), {}, 0, meta={"when": {1, 2}})


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, None])
def test_bad_seed(rng, seed):
    with pytest.raises(RunRecordError, match="seed must be a non-negative int"):
        RunRecord(make_arrays(rng), {}, seed)


def test_big_and_numpy_seeds(rng, tmp_path):
    big = 2**127 + 5  # SeedSequence entropy can be this large; JSON ints have no limit
    assert load_run(save_run(RunRecord(make_arrays(rng), {}, big), tmp_path / "b")).seed == big
    assert RunRecord(make_arrays(rng), {}, np.uint64(9)).seed == 9


# ---------------------------------------------------------------------------
# comparison
# ---------------------------------------------------------------------------

def test_records_equal_means_bit_identical(rng):
    arrays = make_arrays(rng)
    a = RunRecord(arrays, {"k": 1}, 3, meta={"wall_s": 1.0})
    assert records_equal(a, RunRecord(arrays, {"k": 1}, 3, meta={"wall_s": 2.0}))
    assert not records_equal(a, RunRecord(arrays, {"k": 1}, 3, meta={"wall_s": 2.0}),
                             compare_meta=True)
    nudged = dict(arrays, x_est=arrays["x_est"].copy())
    nudged["x_est"][5, 2] = np.nextafter(nudged["x_est"][5, 2], np.inf)  # one ulp
    diffs = record_differences(a, RunRecord(nudged, {"k": 1}, 3))
    assert diffs == ["array 'x_est': 1 element(s) differ, first at (5, 2)"]
    signed = dict(arrays, margin=arrays["margin"].copy())
    signed["margin"][0] = 0.0
    other = dict(arrays, margin=signed["margin"].copy())
    other["margin"][0] = -0.0  # equal as numbers, different bits
    assert not records_equal(RunRecord(signed, {}, 0), RunRecord(other, {}, 0))
    assert record_differences(a, RunRecord(arrays, {"k": 2}, 4)) == [
        "seed 3 != 4", "config differs at key(s) ['k']"]
    fewer = {k: v for k, v in arrays.items() if k != "phase"}
    assert "only in first ['phase']" in record_differences(a, RunRecord(fewer, {"k": 1}, 3))[0]
    as32 = dict(arrays, a_true=arrays["a_true"].astype(np.float64))
    assert "dtype float32 != float64" in record_differences(a, RunRecord(as32, {"k": 1}, 3))[0]


# ---------------------------------------------------------------------------
# atomic writes
# ---------------------------------------------------------------------------

def test_crash_mid_save_keeps_old_file_and_leaves_no_temp(tmp_path, rng, monkeypatch):
    path = tmp_path / "run.npz"
    old = make_record(rng, seed=1)
    save_run(old, path)
    before = path.read_bytes()

    real_write_array = np.lib.format.write_array
    calls = {"n": 0}

    def failing_write_array(*args, **kwargs):
        # Let the header and a few arrays reach the temp file, then die.
        calls["n"] += 1
        if calls["n"] > 3:
            raise OSError("disk full (simulated)")
        return real_write_array(*args, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", failing_write_array)
    with pytest.raises(OSError, match="disk full"):
        save_run(make_record(rng, seed=2), path)
    assert calls["n"] == 4
    assert path.read_bytes() == before
    assert records_equal(load_run(path), old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_interrupted_first_save_leaves_nothing(tmp_path, rng, monkeypatch, exc):
    def write_half_then_raise(fileobj, members):
        fileobj.write(b"PK\x03\x04 partial")
        raise exc("interrupted")

    monkeypatch.setattr(rio, "_write_npz", write_half_then_raise)
    with pytest.raises(exc):
        save_run(make_record(rng), tmp_path / "new.npz")
    assert list(tmp_path.iterdir()) == []


def test_save_into_missing_directory(tmp_path, rng):
    with pytest.raises(RunFileError, match="does not exist"):
        save_run(make_record(rng), tmp_path / "nowhere" / "run.npz")
    with pytest.raises(TypeError, match="RunRecord"):
        save_run({"t": np.zeros(3)}, tmp_path / "run.npz")


def test_odd_array_names_survive(tmp_path, rng):
    # Names that would collide with np.savez_compressed's own parameters.
    arrays = make_arrays(rng)
    arrays["file"] = np.arange(N)
    arrays["allow_pickle"] = np.ones(N, dtype=bool)
    record = RunRecord(arrays, {}, 0)
    assert records_equal(load_run(save_run(record, tmp_path / "odd.npz")), record)


# ---------------------------------------------------------------------------
# bad files
# ---------------------------------------------------------------------------

def test_missing_file(tmp_path):
    with pytest.raises(RunFileError, match=r"run file .*nothere\.npz does not exist"):
        load_run(tmp_path / "nothere.npz")
    with pytest.raises(RunFileError, match="is a directory"):
        load_run(tmp_path)


def test_truncated_file(tmp_path, rng):
    path = save_run(make_record(rng, n=200), tmp_path / "run.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RunFileError, match=r"run\.npz is truncated or corrupt"):
        load_run(path)
    with pytest.raises(RunFileError, match="truncated or corrupt"):
        read_header(path)


def test_corrupt_member_bytes(tmp_path, rng):
    # Intact zip directory but a damaged compressed stream: fails on the CRC
    # or the inflate, which must still come out as RunFileError.
    path = save_run(make_record(rng, n=200), tmp_path / "run.npz")
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("x_true.npy")
    data = bytearray(path.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + 20  # inside the compressed data
    for i in range(start, start + 64):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(RunFileError, match=r"truncated or corrupt.*'x_true'"):
        load_run(path)


@pytest.mark.parametrize("content, pattern", [
    (b"", "is empty"),
    (bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8)),
     "not a .npz \\(zip\\) archive"),
    (b"PK\x03\x04" + bytes(500), "truncated or corrupt"),
])
def test_garbage_files(tmp_path, content, pattern):
    path = tmp_path / "junk.npz"
    path.write_bytes(content)
    with pytest.raises(RunFileError, match=pattern):
        load_run(path)


def test_plain_npy_is_refused(tmp_path):
    path = tmp_path / "x.npz"
    with open(path, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(RunFileError, match="not a t2biped run file"):
        load_run(path)


def test_wrong_schema_version(tmp_path, rng):
    record = make_record(rng)
    header = good_header(record)
    header["schema_version"] = 999
    write_raw(tmp_path / "future.npz", header, dict(record.arrays))
    with pytest.raises(RunFileError,
                       match=r"written by schema version 999, .* reads schema version 2.*upgrade"):
        load_run(tmp_path / "future.npz")
    header["schema_version"] = 0
    write_raw(tmp_path / "past.npz", header, dict(record.arrays))
    with pytest.raises(RunFileError, match="schema version 0"):
        load_run(tmp_path / "past.npz")
    # a schema-1 file (one step, no step arrays) is read, the step arrays filled in
    header["schema_version"] = 1
    one = {k: v for k, v in record.arrays.items() if k not in ("step_index", "stance_ankle_x")}
    header["arrays"] = [e for e in header["arrays"] if e["name"] in one]
    write_raw(tmp_path / "v1.npz", header, one)
    old = load_run(tmp_path / "v1.npz")
    assert np.all(old["step_index"] == 0) and np.all(old["stance_ankle_x"] == 0)
    np.testing.assert_array_equal(old["x_true"], record["x_true"])
    header["schema_version"] = "1"
    write_raw(tmp_path / "str.npz", header, dict(record.arrays))
    with pytest.raises(RunFileError, match="not an integer"):
        load_run(tmp_path / "str.npz")


def test_header_problems(tmp_path, rng):
    record = make_record(rng)
    arrays = dict(record.arrays)
    cases = {
        "noheader": (None, f"no {HEADER_KEY} member"),
        "notjson": (b"{not json", "header is not valid UTF-8 JSON"),
        "notutf8": (b"\xff\xfe\x00", "header is not valid UTF-8 JSON"),
        "list": (b"[1, 2]", "header must be a JSON object"),
        "format": (dict(good_header(record), format="other-tool"),
                   "not a t2biped run file: header format is 'other-tool'"),
        "config": (dict(good_header(record), config=[1]), "header key 'config' must be"),
        "noseed": ({k: v for k, v in good_header(record).items() if k != "seed"}, "no 'seed'"),
    }
    for name, (header, pattern) in cases.items():
        path = tmp_path / f"{name}.npz"
        write_raw(path, header, arrays)
        with pytest.raises(RunFileError, match=pattern):
            load_run(path)


def test_missing_required_array_in_file(tmp_path, rng):
    record = make_record(rng)
    header = good_header(record)
    header["arrays"] = [e for e in header["arrays"] if e["name"] != "tau"]
    arrays = {k: v for k, v in record.arrays.items() if k != "tau"}
    write_raw(tmp_path / "notau.npz", header, arrays)
    with pytest.raises(RunFileError, match="lacks required array.*tau"):
        load_run(tmp_path / "notau.npz")
    # Listed in the header but gone from the archive.
    write_raw(tmp_path / "lost.npz", good_header(record), arrays)
    with pytest.raises(RunFileError, match="tau listed in the header are not in the archive"):
        load_run(tmp_path / "lost.npz")


def test_arrays_inconsistent_with_header(tmp_path, rng):
    record = make_record(rng)
    arrays = dict(record.arrays)
    arrays["x_est"] = np.zeros((N, 11))
    write_raw(tmp_path / "shape.npz", good_header(record), arrays)
    with pytest.raises(RunFileError, match=r"'x_est' has shape \(7, 11\).*header says shape \(7, 12\)"):
        load_run(tmp_path / "shape.npz")
    arrays = dict(record.arrays, a_true=record.a_true.astype(np.float64))
    write_raw(tmp_path / "dtype.npz", good_header(record), arrays)
    with pytest.raises(RunFileError, match=r"'a_true' .* dtype float64, but the header says .* float32"):
        load_run(tmp_path / "dtype.npz")
    arrays = dict(record.arrays, sneaky=np.zeros(N))
    write_raw(tmp_path / "extra.npz", good_header(record), arrays)
    with pytest.raises(RunFileError, match="sneaky that its header does not list"):
        load_run(tmp_path / "extra.npz")


def test_invalid_values_in_file(tmp_path, rng):
    record = make_record(rng)
    arrays = dict(record.arrays, zmp_true=record.zmp_true.copy())
    arrays["zmp_true"][1, 0] = np.nan
    write_raw(tmp_path / "nan.npz", good_header(record), arrays)
    with pytest.raises(RunFileError, match=r"invalid run record: array 'zmp_true' has 1 non-finite"):
        load_run(tmp_path / "nan.npz")


def test_object_array_in_file_is_not_unpickled(tmp_path, rng):
    record = make_record(rng)
    arrays = dict(record.arrays, flc_inputs=np.array([None] * N, dtype=object))
    write_raw(tmp_path / "pickle.npz", good_header(record), arrays)
    with pytest.raises(RunFileError, match="'flc_inputs'"):
        load_run(tmp_path / "pickle.npz")


def test_errors_are_catchable_as_project_and_value_errors(tmp_path):
    with pytest.raises(T2BipedError):
        load_run(tmp_path / "none.npz")
    with pytest.raises(ValueError):
        load_run(tmp_path / "none.npz")
    assert issubclass(RunFileError, RunRecordError)


@pytest.mark.parametrize("config, message", [
    ({"a": {"b": [1.0, float("nan")]}}, r"config\['a'\]\['b'\]\[1\] is nan"),
    ({"a": [{"c": {1: 2}}]}, r"config\['a'\]\[0\]\['c'\] has key 1 of type int"),
    ({"x": [object()]}, r"config\['x'\]\[0\] is a object"),
])
def test_a_bad_config_entry_is_named_by_its_path(config, message):
    from t2biped.records.record import RunRecordError, _json_value

    with pytest.raises(RunRecordError, match=message):
        _json_value(config, "config")


def test_json_normalization_turns_numpy_scalars_and_tuples_into_python():
    from t2biped.records.record import _json_value

    out = _json_value({"a": (np.float64(1.5), np.int64(2), np.bool_(True)), "b": np.arange(3)}, "meta")
    assert out == {"a": [1.5, 2, True], "b": [0, 1, 2]}
    assert [type(v) for v in out["a"]] == [float, int, bool]
