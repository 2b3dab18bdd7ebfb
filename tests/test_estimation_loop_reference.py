"""The biped's loop and the single-run filters give the numbers they gave on
the base commit of issue 25 (references in tests/data, see _loop_reference.py):
the filterpy-shaped surface must not move the paper's path."""

from __future__ import annotations

import json

import numpy as np
import pytest

import _loop_reference as ref
from t2biped.records.run_files import load_run, record_differences
from t2biped.sim import simulate

#: Arrays the records gained after the base commit (new quantities, new names): the
#: support interval the margin is taken against (issue 19). The rest stays bit for bit
#: but for ROUNDED_SINCE.
ADDED_SINCE = ("support",)
#: Arrays whose operation order changed after the base commit, to rounding, all recorded and never
#: fed back (issue 24): the believed ZMP's acceleration is one ``abaInParallel`` for the batch, a few
#: ulps from ``pin.aba``; the believed ZMP's and the rigid plant's ground wrench (its CoP, the true
#: ZMP, the margin) come from one RNEA on the model put on a free base (robot.ground_batch), not
#: from the centroidal momentum rate; the swing sole's clearance from NumPy forward kinematics over
#: the batch (robot.frames_batch). Within 1e-12 (m; N for the force, 1e-12 relative).
ROUNDED_SINCE = ("zmp_believed", "margin_believed", "zmp_true", "margin", "cop", "swing_clearance")
RELATIVE_SINCE = ("ground_force",)

SAME_MACHINE = json.loads((ref.DATA / "reference_fingerprint.json").read_text())["fingerprint"] == ref.fingerprint()


def _assert_same(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    if SAME_MACHINE:
        assert np.array_equal(actual, expected, equal_nan=True), what
    else:  # other kernels: rounding differences only (see _loop_reference.py)
        np.testing.assert_allclose(actual, expected, rtol=1e-8, atol=1e-12, err_msg=what)


@pytest.mark.parametrize("estimator", ref.LOOP_ESTIMATORS)
def test_loop_record_equals_the_base_commit(estimator: str) -> None:
    saved = load_run(ref.DATA / f"loop_reference_{estimator}.npz")
    now = simulate(ref.loop_config(estimator), seed=ref.LOOP_SEED)
    if SAME_MACHINE:
        added = sorted(set(now.names) - set(saved.names))
        assert set(added) <= set(ADDED_SINCE), added
        for name in added:  # no foot measures its support on the welded plant: the stance sole
            assert (now[name] == [now.meta["heel_x"], now.meta["toe_x"]]).all(), name
        diffs = [d for d in record_differences(now, saved) if not d.startswith("array names differ")
                 and not any(d.startswith(f"array {name!r}") for name in ROUNDED_SINCE + RELATIVE_SINCE)]
        assert diffs == [] and set(saved.names) <= set(now.names)
        for name in ROUNDED_SINCE:
            np.testing.assert_allclose(now[name], saved[name], rtol=0, atol=1e-12, err_msg=name)
        for name in RELATIVE_SINCE:
            np.testing.assert_allclose(now[name], saved[name], rtol=1e-12, atol=0, err_msg=name)
    else:
        for name in ("x_true", "x_est", "tau", "zmp_true", "margin"):
            _assert_same(getattr(now, name), getattr(saved, name), name)


def test_single_filters_equal_the_base_commit() -> None:
    saved = np.load(ref.DATA / "single_filter_reference.npz")
    now = ref.single_runs()
    assert sorted(now) == sorted(saved.files)
    for key in saved.files:
        _assert_same(now[key], saved[key], key)
