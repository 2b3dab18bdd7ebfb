"""Before/after check that a change leaves the loop's records bit-identical.

    python tests/check_records_identical.py save BEFORE.pkl     # on the old code
    python tests/check_records_identical.py compare BEFORE.pkl  # on the new code
    python tests/check_records_identical.py compare BEFORE.pkl --tol 1e-12

``--tol T``: an array agrees where every element has |a - b| <= T max(1, |a|)
(absolute below 1, relative above; NaN where the other is NaN, booleans and
integers exactly); the report then lists the largest absolute and relative
difference of every array name over all configurations and seeds.

Runs ``simulate_many`` for every controller {t2flc, t1flc, ctc, pid} x
estimator {srukf, ukf, ekf, pf, none} x reading {model, state, torque} on
seeds [0, 1, 2] (one lockstep batch per configuration), and compares every
array of every record with ``np.array_equal`` (NaN equal to NaN) and the
``repr`` of its meta, config and seed (a meta's floats within ``--tol``). Exits 1 on any difference. Not a
pytest module (it takes minutes); the issue-24 commits quote its output.
"""

from __future__ import annotations

import itertools
import pickle
import re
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


def _agree(a: np.ndarray, b: np.ndarray, tol: float, worst: dict, name: str) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if tol == 0.0 or a.dtype.kind not in "fc":
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    if not np.array_equal(nan_a, nan_b):
        return False
    ok = ~nan_a
    if not np.array_equal(np.isinf(a[ok]), np.isinf(b[ok])) or not np.array_equal(a[np.isinf(a)], b[np.isinf(b)]):
        return False
    fin = ok & ~np.isinf(a)
    diff = np.abs(a[fin] - b[fin])
    scale = np.abs(a[fin])
    if diff.size:
        rel = diff / np.maximum(scale, np.finfo(float).tiny)
        w = worst.setdefault(name, [0.0, 0.0])
        w[0], w[1] = max(w[0], float(diff.max())), max(w[1], float(np.where(diff > 0, rel, 0.0).max()))
    return bool((diff <= tol * np.maximum(1.0, scale)).all())


def _meta_agree(a: str, b: str, tol: float) -> bool:
    """Two reprs equal, or (with a tolerance) equal but for floats within it."""
    if a == b or tol == 0.0:
        return a == b
    number = r"-?\d+\.\d*(?:e[-+]?\d+)?|-?\d+e[-+]?\d+"
    fa, fb = re.findall(number, a), re.findall(number, b)
    if re.sub(number, "#", a) != re.sub(number, "#", b) or len(fa) != len(fb):
        return False
    return all(abs(float(x) - float(y)) <= tol * max(1.0, abs(float(x))) for x, y in zip(fa, fb))


def compare(before: dict, after: dict, tol: float = 0.0, worst: dict | None = None) -> list[str]:
    """Differences between two snapshots (bit for bit, or within ``tol``); ``worst`` collects
    each array name's largest [absolute, relative] difference."""
    worst = {} if worst is None else worst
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
                if name in b[0] and not _agree(a[0][name], b[0][name], tol, worst, name):
                    diffs.append(f"{where}: array {name} differs")
            for i, what in ((1, "meta"), (2, "config"), (3, "seed")):
                if not (_meta_agree(a[i], b[i], tol) if i == 1 else a[i] == b[i]):
                    diffs.append(f"{where}: {what} differs")
    return diffs


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    tol = 0.0
    if "--tol" in argv:
        i = argv.index("--tol")
        tol = float(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    mode, path = argv
    now = snapshot()
    if mode == "save":
        with open(path, "wb") as f:
            pickle.dump(now, f)
        print(f"saved {len(now)} configurations x {len(SEEDS)} seeds to {path}")
        return 0
    with open(path, "rb") as f:
        before = pickle.load(f)
    worst: dict = {}
    diffs = compare(before, now, tol, worst)
    n_arrays = sum(len(run[0]) for runs in now.values() for run in runs if run[0] != "error")
    n_err = sum(run[0] == "error" for runs in now.values() for run in runs)
    same = "all bit-identical" if tol == 0.0 else f"all within {tol:g}"
    print(f"{len(now)} configurations x {len(SEEDS)} seeds, {n_arrays} arrays compared "
          f"({n_err} runs ended in an error, compared by repr): "
          + (same if not diffs else f"{len(diffs)} differences"))
    for d in diffs[:50]:
        print("  " + d)
    if tol:
        print("largest difference per array (absolute, relative; arrays not listed: bit-identical):")
        for name, (da, dr) in sorted(worst.items()):
            if da or dr:
                print(f"  {name:<22} {da:.2e}  {dr:.2e}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
