"""Time spent in an estimator's ``predict`` and ``update`` during ``simulate``.

The loop takes an ``estimator_wrapper`` (:func:`t2biped.loop.lockstep.simulate_many`):
called on every estimator it builds, it returns the object the loop uses.
:meth:`TimerProbe.wrap` returns a :class:`TimedEstimator`, a transparent
proxy that forwards every call and attribute to the real estimator and adds
up the wall time (``time.perf_counter``) of its ``predict`` and ``update``
calls. The numbers of the run are untouched (the same methods run on the
same inputs).

Batched estimators. ``simulate_many`` runs the SRUKF, UKF and EKF as *one*
batched filter for all its runs: a :class:`TimedBatchEstimator` times each
batched ``predict``/``update`` call and charges every run that was active in
it an equal share, the call's time divided by the number of active runs.
The probe then holds one per-run view (:class:`RunShare`) per run of the
batch, so ``probe.estimators[b]`` is run b's estimator time (for B = 1, the
time of the filter itself).

Usage::

    with estimator_timer() as probe:
        records = simulate_many(config, seeds, estimator_wrapper=probe.wrap)
    probe.timing()
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Any, Iterator

import numpy as np

__all__ = ["TimedEstimator", "TimedBatchEstimator", "RunShare", "TimerProbe", "estimator_timer"]



class TimedEstimator:
    """Proxy adding up the time of ``predict`` and ``update`` of ``inner``."""

    def __init__(self, inner: Any) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "predict_s", 0.0)
        object.__setattr__(self, "update_s", 0.0)
        object.__setattr__(self, "n_predict", 0)
        object.__setattr__(self, "n_update", 0)

    def predict(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self._inner.predict(*args, **kwargs)
        finally:
            object.__setattr__(self, "predict_s", self.predict_s + time.perf_counter() - t0)
            object.__setattr__(self, "n_predict", self.n_predict + 1)

    def update(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self._inner.update(*args, **kwargs)
        finally:
            object.__setattr__(self, "update_s", self.update_s + time.perf_counter() - t0)
            object.__setattr__(self, "n_update", self.n_update + 1)

    def __getattr__(self, name: str) -> Any:
        return getattr(object.__getattribute__(self, "_inner"), name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._inner, name, value)

    def __repr__(self) -> str:
        return f"TimedEstimator({self._inner!r})"


class TimedBatchEstimator:
    """Proxy timing a batched estimator's ``predict`` and ``update`` and sharing
    each call's time equally among the runs active in it (per-run arrays)."""

    def __init__(self, inner: Any) -> None:

        B = int(inner.n_runs)
        for name, value in (("_inner", inner), ("predict_s", np.zeros(B)), ("update_s", np.zeros(B)),
                            ("n_predict", np.zeros(B, dtype=int)), ("n_update", np.zeros(B, dtype=int))):
            object.__setattr__(self, name, value)

    def _timed(self, method: str, args: Any, kwargs: Any) -> Any:
        act = self._inner.active
        t0 = time.perf_counter()
        try:
            return getattr(self._inner, method)(*args, **kwargs)
        finally:
            dt = time.perf_counter() - t0
            n = int(act.sum())
            if n:
                getattr(self, f"{method}_s")[act] += dt / n
                getattr(self, f"n_{method}")[act] += 1

    def predict(self, *args: Any, **kwargs: Any) -> Any:
        return self._timed("predict", args, kwargs)

    def update(self, *args: Any, **kwargs: Any) -> Any:
        return self._timed("update", args, kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(object.__getattribute__(self, "_inner"), name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._inner, name, value)

    def __repr__(self) -> str:
        return f"TimedBatchEstimator({self._inner!r})"


class RunShare:
    """Run ``b``'s share of a :class:`TimedBatchEstimator` (the attributes of a
    :class:`TimedEstimator`)."""

    def __init__(self, batch: TimedBatchEstimator, b: int) -> None:
        self._batch, self._b = batch, b

    @property
    def predict_s(self) -> float:
        return float(self._batch.predict_s[self._b])

    @property
    def update_s(self) -> float:
        return float(self._batch.update_s[self._b])

    @property
    def n_predict(self) -> int:
        return int(self._batch.n_predict[self._b])

    @property
    def n_update(self) -> int:
        return int(self._batch.n_update[self._b])


class TimerProbe:
    """Collects the estimators it wrapped (:meth:`wrap`), one timing per run."""

    def __init__(self) -> None:
        self.estimators: list[Any] = []   # TimedEstimator or RunShare, one per run

    def wrap(self, estimator: Any, batched: bool) -> Any:
        """The estimator the loop should use: a timed proxy, registered here."""
        if estimator is None:
            return None
        if batched:
            timed = TimedBatchEstimator(estimator)
            self.estimators.extend(RunShare(timed, b) for b in range(estimator.n_runs))
            return timed
        timed = TimedEstimator(estimator)
        self.estimators.append(timed)
        return timed

    def timing(self) -> dict[str, float]:
        """``estimator_s`` (predict + update), its parts and call counts;
        empty when the run had no estimator."""
        if not self.estimators:
            return {}
        return {
            "estimator_s": sum(e.predict_s + e.update_s for e in self.estimators),
            "predict_s": sum(e.predict_s for e in self.estimators),
            "update_s": sum(e.update_s for e in self.estimators),
            "n_predict": float(sum(e.n_predict for e in self.estimators)),
            "n_update": float(sum(e.n_update for e in self.estimators)),
        }


@contextmanager
def estimator_timer() -> Iterator[TimerProbe]:
    """A fresh probe; pass ``probe.wrap`` as the loop's ``estimator_wrapper``."""
    yield TimerProbe()
