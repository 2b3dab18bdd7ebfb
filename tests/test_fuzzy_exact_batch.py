""":mod:`t2biped.fuzzy.exact_batch` against the scalar inference it stands for, bit for bit.

The truth is each controller's own scalar path, one input at a time. Inputs: uniform over
and beyond the universes (past the clip bounds, where grades underflow), the set means and
the switch points themselves (ties of ``c >= y``), and the loop's own inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.fuzzy import T1FLC, T2FLC, exact_batch


def _inputs(flc, n: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    (hl, hh), (al, ah) = flc.preset.hip.universe, flc.preset.ankle.universe
    wh, wa = hh - hl, ah - al
    xh = rng.uniform(hl - 2 * wh, hh + 2 * wh, n)
    xa = rng.uniform(al - 2 * wa, ah + 2 * wa, n)
    # the sets' own means and edges: the branches' ties
    means_h = np.array([m for s in flc.preset.hip.sets for m in s[1:3]])
    means_a = np.array([m for s in flc.preset.ankle.sets for m in s[1:3]])
    grid_h, grid_a = np.meshgrid(means_h, means_a)
    return np.concatenate([xh, grid_h.ravel(), [hl, hh, 0.0]]), np.concatenate([xa, grid_a.ravel(), [al, ah, 0.0]])


@pytest.mark.parametrize("cls", [T1FLC, T2FLC])
@pytest.mark.parametrize("preset", ["paper", "calibrated"])
def test_many_equals_the_scalar_path_bit_for_bit(cls, preset):
    flc = cls(preset)
    assert exact_batch.supports(flc)
    xh, xa = _inputs(flc)
    batch = exact_batch.many(flc, xh, xa)
    scalar = np.array([flc(float(h), float(a)) for h, a in zip(xh, xa)])
    assert batch.shape == scalar.shape
    assert np.array_equal(batch, scalar), np.abs(batch - scalar).max()


def test_many_is_the_same_at_every_batch_size():
    flc = T2FLC("paper")
    xh, xa = _inputs(flc, 200)
    whole = exact_batch.many(flc, xh, xa)
    for b in (0, 7, len(xh) - 1):
        assert exact_batch.many(flc, xh[b:b + 1], xa[b:b + 1])[0] == whole[b]


def test_other_type_reductions_are_not_claimed():
    assert not exact_batch.supports(T2FLC("paper", method="km"))
    assert not exact_batch.supports(lambda h, a: 0.0)
