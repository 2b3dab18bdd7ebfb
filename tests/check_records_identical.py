"""Before/after check that a change leaves the loop's records bit-identical.

    python tests/check_records_identical.py save BEFORE.pkl     # on the old code
    python tests/check_records_identical.py compare BEFORE.pkl  # on the new code

Runs ``simulate_many`` for every controller {t2flc, t1flc, ctc, pid} x
estimator {srukf, ukf, ekf, pf, none} x reading {model, state, torque} on
seeds [0, 1, 2] (one lockstep batch per configuration), and compares every
array of every record with ``np.array_equal`` (NaN equal to NaN) and the
``repr`` of its meta, config and seed. Exits 1 on any difference. Not a
pytest module (it takes minutes); the issue-24 commits quote its output.
"""

from __future__ import annotations

import itertools
import pickle
import sys

import numpy as np

from t2biped.sim import SimConfig, simulate_many

CONTROLLERS = ("t2flc", "t1flc", "ctc", "pid")
ESTIMATORS = ("srukf", "ukf", "ekf", "pf", "none")
READINGS = ("model", "state", "torque")
SEEDS = [0, 1, 2]


def snapshot() -> dict:
    out = {}
    for c, e, r in itertools.product(CONTROLLERS, ESTIMATORS, READINGS):
        config = SimConfig(controller=c, estimator=e, process_noise_on=r)
        runs = []
        for rec in simulate_many(config, SEEDS, errors="return"):
            if isinstance(rec, Exception):
                runs.append(("error", repr(rec)))
            else:
                runs.append(({name: np.array(rec[name]) for name in rec.names},
                             repr(rec.meta), repr(rec.config), repr(rec.seed)))
        out[(c, e, r)] = runs
    return out


def compare(before: dict, after: dict) -> list[str]:
    diffs = []
    for key in before:
        for seed, (a, b) in zip(SEEDS, zip(before[key], after[key])):
            where = f"{key} seed {seed}"
            if a[0] == "error" or b[0] == "error":
                if a != b:
                    diffs.append(f"{where}: {a!r} != {b!r}")
                continue
            if sorted(a[0]) != sorted(b[0]):
                diffs.append(f"{where}: array names differ")
            for name in a[0]:
                if name in b[0] and not (a[0][name].shape == b[0][name].shape and a[0][name].dtype == b[0][name].dtype
                                         and np.array_equal(a[0][name], b[0][name], equal_nan=True)):
                    diffs.append(f"{where}: array {name} differs")
            for i, what in ((1, "meta"), (2, "config"), (3, "seed")):
                if a[i] != b[i]:
                    diffs.append(f"{where}: {what} differs")
    return diffs


def main(argv: list[str]) -> int:
    mode, path = argv
    now = snapshot()
    if mode == "save":
        with open(path, "wb") as f:
            pickle.dump(now, f)
        print(f"saved {len(now)} configurations x {len(SEEDS)} seeds to {path}")
        return 0
    with open(path, "rb") as f:
        before = pickle.load(f)
    diffs = compare(before, now)
    n_arrays = sum(len(run[0]) for runs in now.values() for run in runs if run[0] != "error")
    n_err = sum(run[0] == "error" for runs in now.values() for run in runs)
    print(f"{len(now)} configurations x {len(SEEDS)} seeds, {n_arrays} arrays compared "
          f"({n_err} runs ended in an error, compared by repr): "
          + ("all bit-identical" if not diffs else f"{len(diffs)} differences"))
    for d in diffs[:50]:
        print("  " + d)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
