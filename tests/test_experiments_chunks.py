"""The grid's chunking (:func:`t2biped.experiments.backends._chunks`): lockstep batches kept whole.

Checked against brute force: every index once, in order; no chunk over the size; a
configuration's seeds split only when they do not fit, then into the fewest nearly equal
pieces; and no two consecutive chunks that could have been one.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from t2biped.experiments.backends import _chunks
from t2biped.experiments.runs import MAX_CHUNK, RunSpec, _lockstep_key


def _specs(group_sizes, kinds=None):
    specs = []
    for g, n in enumerate(group_sizes):
        kind = "simulate" if kinds is None else kinds[g]
        options = {} if kind == "simulate" else {"replay_estimator": "ukf"}
        specs += [RunSpec(config={"kp": 100.0 + g}, seed=s, kind=kind, options=options)
                  for s in range(n)]
    return list(enumerate(specs))


def _pieces(chunk):
    """A chunk's lockstep batches as run_chunk forms them (consecutive equal keys)."""
    out = []
    for key, group in itertools.groupby(chunk, key=lambda item: _lockstep_key(item[1])):
        group = list(group)
        out += [group] if key is not None else [[g] for g in group]
    return out


@pytest.mark.parametrize("sizes,size", [([10] * 7, 16), ([20, 3, 3, 40, 1], 16), ([5] * 9, 4),
                                        ([1] * 30, 7), ([64, 65, 130], None), ([7, 9, 2], 1)])
def test_chunks_keep_lockstep_batches_whole_and_equal(sizes, size):
    indexed = _specs(sizes)
    chunks = _chunks(indexed, 1, size)
    cap = size if size is not None else max(1, min(MAX_CHUNK, -(-len(indexed) // 4)))
    assert [i for chunk in chunks for i, _ in chunk] == list(range(len(indexed)))
    assert all(1 <= len(c) <= cap for c in chunks)
    # per configuration: the fewest pieces of at most cap runs, their lengths differing by <= 1
    by_group: dict = {}
    for chunk in chunks:
        for piece in _pieces(chunk):
            by_group.setdefault(_lockstep_key(piece[0][1]), []).append(len(piece))
    for n, (key, lengths) in zip(sizes, by_group.items()):
        assert sum(lengths) == n
        assert len(lengths) == -(-n // cap)
        assert max(lengths) - min(lengths) <= 1
    # greedy packing: the next chunk's first piece would not have fit in the one before
    for a, b in zip(chunks, chunks[1:]):
        assert len(a) + len(_pieces(b)[0]) > cap


def test_chunks_of_other_kinds_are_packed_one_spec_at_a_time():
    indexed = _specs([3, 3], kinds=["replay", "replay"])  # no lockstep key: any cut is allowed
    chunks = _chunks(indexed, 1, 4)
    assert [len(c) for c in chunks] == [4, 2]


def test_table3_grid_runs_one_batch_per_configuration():
    """The serial 10-seed Table 3 grid: each configuration's runs (its seeds, both noise levels and
    the three readings, after deduplication) in one lockstep batch."""
    from t2biped.loop.floor import _grid_specs
    from t2biped.experiments.runs import _deduplicate

    specs = _grid_specs(10, None)
    to_run = _deduplicate(specs)[0]
    chunks = _chunks([(i, specs[i]) for i in to_run], 1, None)
    pieces = [p for c in chunks for p in _pieces(c)]
    configurations = {(s.config["controller"], s.config["estimator"], s.config["preset"]) for s in specs}
    assert len(pieces) == len(configurations) == 10
    for piece in pieces:
        assert len({(s.config["controller"], s.config["estimator"], s.config["preset"]) for _, s in piece}) == 1
    assert sorted(i for p in pieces for i, _ in p) == sorted(to_run)


def test_interleaved_readings_gather_into_one_batch():
    """Specs listed reading-major (as table3_specs lists them): one configuration's readings and noise
    levels gathered into one piece, in the order its key first appears; other kinds stay in place."""
    def spec(controller, reading, noise, seed):
        return RunSpec(config={"controller": controller, "process_noise": noise, "measurement_noise": noise,
                               "process_noise_on": reading}, seed=seed)

    specs = [spec(c, r, n, s) for r in ("model", "state") for c in ("pid", "ctc") for n in (0.0, 1e-3)
             for s in (0, 1)]
    specs.insert(3, RunSpec(config={}, seed=0, kind="replay", options={"replay_estimator": "ukf"}))
    chunks = _chunks(list(enumerate(specs)), 1, 64)
    pieces = [p for c in chunks for p in _pieces(c)]
    assert [[s.config.get("controller") for _, s in p] for p in pieces] == [["pid"] * 8, [None], ["ctc"] * 8]
    assert sorted(i for p in pieces for i, _ in p) == list(range(len(specs)))


def test_lockstep_key_ignores_exactly_the_run_noise_fields():
    from t2biped.experiments.runs import _RUN_NOISE_FIELDS
    from t2biped.loop.lockstep import RUN_NOISE_FIELDS

    assert _RUN_NOISE_FIELDS == set(RUN_NOISE_FIELDS)


@pytest.mark.parametrize("controller,estimator", [("t2flc", "srukf"), ("pid", "none"), ("ctc", "ukf")])
def test_zero_noise_readings_give_the_same_records(controller, estimator):
    """What lets _deduplicate share one run across the readings: at zero noise on the rigid
    plant the three readings' records are equal, array by array (the meta names the reading)."""
    from t2biped.sim import SimConfig, simulate

    records = [simulate(SimConfig(controller=controller, estimator=estimator, process_noise=0.0,
                                  measurement_noise=0.0, process_noise_on=r), 0) for r in ("model", "state", "torque")]
    for other in records[1:]:
        assert records[0].names == other.names
        for name in records[0].names:
            assert np.array_equal(np.asarray(records[0][name]), np.asarray(other[name]), equal_nan=True), name


def test_deduplicate_shares_readings_only_without_process_noise():
    from t2biped.experiments.runs import _deduplicate

    def spec(reading, noise, seed=0, plant="rigid"):
        return RunSpec(config={"controller": "t2flc", "estimator": "srukf", "process_noise": noise,
                               "measurement_noise": 0.0, "process_noise_on": reading, "plant": plant}, seed=seed)

    zero = [spec(r, 0.0, s) for r in ("model", "state", "torque") for s in (0, 1)]
    to_run, copies = _deduplicate(zero)
    assert to_run == [0] and set(copies) == set(range(1, 6)) and set(copies.values()) == {0}
    noisy = [spec(r, 1e-3) for r in ("model", "state", "torque")]  # process noise: random, all run
    assert _deduplicate(noisy)[0] == [0, 1, 2]
    mujoco = [spec(r, 0.0, plant="mujoco") for r in ("model", "state")]  # not the rigid plant: per reading
    assert _deduplicate(mujoco)[0] == [0, 1]


def test_deduplicate_keeps_the_readings_of_a_gait_with_its_own_walk():
    """The preview walk has its own runner: its readings are not shared (only the Figure 2 loop's are)."""
    from t2biped.experiments.runs import _deduplicate

    specs = [RunSpec(config={"controller": "ctc", "estimator": "none", "gait_name": "preview",
                             "process_noise": 0.0, "measurement_noise": 0.0, "process_noise_on": r}, seed=0)
             for r in ("model", "state")]
    assert _deduplicate(specs)[0] == [0, 1]
