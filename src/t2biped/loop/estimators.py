"""One estimator interface for the loop: a bank of filters over the batch.

The loop asks the bank to ``update`` with y(k), ``predict`` with tau(k) and
``relabel`` across a support exchange; the bank runs the step for every
active run and reports a run whose filter diverges as failed (that run
alone). Two banks implement it:

* :class:`BatchedBank`: one batched filter for the whole batch (SRUKF, UKF,
  EKF; :mod:`t2biped.estimation.batch`), masked to the active runs. A
  :class:`~t2biped.estimation.batch.BatchStepError` names the runs that
  failed; the step is repeated for the others, which get the numbers they
  would get alone (the batched filters are batch-size invariant).
* :class:`PerRunBank`: one filter per run (the particle filters, whose draws
  come from per-run generators), or none (``estimator="none"``: the loop
  reads the measurement).

Numerical failures only are caught (:class:`~t2biped.estimation.base.NumericalError`
from a filter's own checks of NaN, ``LinAlgError`` from a lost positive
definiteness); anything else is a bug and propagates.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from ..estimation.base import NumericalError
from ..estimation.batch import BatchStepError
from .state import BatchState

__all__ = ["EstimatorBank", "BatchedBank", "PerRunBank", "batch_call", "NUMERICAL_FAILURES"]

#: What a filter step raises when it diverges numerically (a caller's mistake, a
#: ParameterError or ShapeError, is a bug and propagates).
NUMERICAL_FAILURES = (NumericalError, np.linalg.LinAlgError)


def batch_call(call: Callable[[np.ndarray], None], mask: np.ndarray,
               fail: Callable[[int, Exception], None]) -> np.ndarray:
    """``call(sel)`` on a batched filter for the runs of ``mask``; returns the runs it committed.

    A :class:`~t2biped.estimation.batch.BatchStepError` commits nothing and
    names its runs: those fail (``fail(b, exc)``) and the step is repeated
    for the others. Any other numerical error is resolved one run at a time.
    """

    sel = mask.copy()
    while sel.any():
        try:
            call(sel.copy())
            return sel
        except BatchStepError as exc:
            runs = [int(b) for b in exc.runs if sel[b]]
            if not runs:
                break
            for b in runs:
                fail(b, exc)
                sel[b] = False
        except NUMERICAL_FAILURES:
            break
    if not sel.any():
        return sel
    ok = np.zeros_like(sel)
    for b in np.flatnonzero(sel):   # the fallback: each run alone
        one = np.zeros_like(sel)
        one[b] = True
        try:
            call(one)
            ok[b] = True
        except NUMERICAL_FAILURES as exc:
            fail(b, exc)
    return ok


class EstimatorBank:
    """The estimators of a batch, behind the three calls the loop makes."""

    def update(self, state: BatchState, Y: np.ndarray, k: int) -> None:
        """Measurement update with y(k); each active run's x^(k|k) into ``state.belief``."""
        self._step(state, "update", Y, state.belief, "x", k)

    def predict(self, state: BatchState, tau: np.ndarray, k: int) -> None:
        """Time update with tau(k); each active run's x^-(k+1|k) into ``state.x_prior``."""
        self._step(state, "predict", tau, state.x_prior, "x_prior", k)

    def relabel(self, state: BatchState, k: int, impact: Callable[[np.ndarray], np.ndarray],
                jacobian: Callable[[np.ndarray], np.ndarray]) -> None:
        """Carry every active run's estimate across the support exchange after sample k:
        the mean through ``impact``, the covariance by ``jacobian`` at the run's estimate."""
        raise NotImplementedError

    def n_recoveries(self, b: int) -> int:
        """How often run b's filter repaired a lost positive definiteness."""
        raise NotImplementedError

    def _step(self, state: BatchState, method: str, argument: np.ndarray, out: np.ndarray, readout: str,
              k: int) -> None:
        raise NotImplementedError


def _diverged(k: int, what: str, exc: Exception) -> str:
    return f"sample {k}: the estimator diverged in {what}: {exc}"


def _diverged_at_exchange(k: int, exc: Exception) -> str:
    return f"sample {k + 1}: the estimator diverged at the support exchange: {exc}"


class BatchedBank(EstimatorBank):
    """One batched filter for the batch (see the module docstring)."""

    def __init__(self, filter_: Any) -> None:
        self.filter = filter_

    def _step(self, state, method, argument, out, readout, k) -> None:
        def call(sel: np.ndarray) -> None:
            self.filter.active = sel
            getattr(self.filter, method)(argument)

        done = batch_call(call, state.active.copy(), lambda b, exc: state.fail(b, _diverged(k, method, exc)))
        out[done] = np.asarray(getattr(self.filter, readout), dtype=float)[done]

    def relabel(self, state, k, impact, jacobian) -> None:
        mask = state.active.copy()
        xs = np.asarray(self.filter.x, dtype=float)
        Js: list = [None] * state.n_runs
        for b in np.flatnonzero(mask):
            try:
                Js[b] = jacobian(xs[b].copy())
            except NUMERICAL_FAILURES as exc:
                state.fail(b, _diverged_at_exchange(k, exc))
                mask[b] = False

        def call(sel: np.ndarray) -> None:
            self.filter.relabel(impact, Js, sel)

        done = batch_call(call, mask, lambda b, exc: state.fail(b, _diverged_at_exchange(k, exc)))
        state.x_prior[done] = np.asarray(self.filter.x_prior, dtype=float)[done]

    def n_recoveries(self, b: int) -> int:
        return int(self.filter.n_recoveries[b])


class PerRunBank(EstimatorBank):
    """One filter per run, or None per run (no estimator)."""

    def __init__(self, filters: Sequence[Any]) -> None:
        self.filters = list(filters)

    def _step(self, state, method, argument, out, readout, k) -> None:
        for b in np.flatnonzero(state.active):
            est = self.filters[b]
            if est is None:
                continue
            try:
                getattr(est, method)(argument[b])
            except NUMERICAL_FAILURES as exc:
                state.fail(b, _diverged(k, method, exc))
                continue
            out[b] = np.asarray(getattr(est, readout), dtype=float)

    def relabel(self, state, k, impact, jacobian) -> None:
        for b in np.flatnonzero(state.active):
            est = self.filters[b]
            if est is None:  # the look-ahead reads the measurement; its prior crosses too
                state.x_prior[b] = impact(state.x_prior[b])
                continue
            try:
                est.relabel(impact, jacobian(np.asarray(est.x, dtype=float)))
            except NUMERICAL_FAILURES as exc:
                state.fail(b, _diverged_at_exchange(k, exc))
                continue
            state.x_prior[b] = np.asarray(est.x_prior, dtype=float)

    def n_recoveries(self, b: int) -> int:
        return int(getattr(self.filters[b], "n_recoveries", 0) or 0)
