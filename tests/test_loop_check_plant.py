"""CheckPlant: a plant state gone NaN or inf fails exactly its runs, in order, and no other."""

from __future__ import annotations

import numpy as np

from t2biped.errors import SimulationError
from t2biped.loop.stages import CheckPlant
from t2biped.loop.state import BatchState, RunState


class _Plant:
    def __init__(self, x):
        self._x = x

    @property
    def x(self):
        return self._x.copy()


def _state(B):
    z = np.zeros(B)
    return BatchState(runs=[RunState(seed=b) for b in range(B)], rec={}, lean=z, trunk_target=z, flc_inputs=z,
                      x_prior=z, tau_prev=z, stance_x=z, active=np.ones(B, dtype=bool))


def test_check_plant_fails_the_runs_whose_state_is_not_finite():
    x = np.ones((5, 12))
    x[1, 3] = np.nan
    x[3, 11] = np.inf
    x[4, 0] = np.nan  # run 4 already stopped (a fall): not checked, not failed
    state = _state(5)
    state.active[4] = False
    state.refresh()
    CheckPlant(_Plant(x))(7, state)
    assert state.active.tolist() == [True, False, True, False, False]
    for b in (1, 3):
        assert isinstance(state.runs[b].error, SimulationError)
        assert str(state.runs[b].error) == "sample 8: the plant state diverged (NaN or inf)"
    assert all(state.runs[b].error is None for b in (0, 2, 4))
