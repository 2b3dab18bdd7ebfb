"""Time spent in an estimator's ``predict`` and ``update`` during ``simulate``.

``simulate`` builds its estimator with ``t2biped.sim.make_estimator`` and
calls only ``update(y)``, ``predict(tau)`` and attribute reads on it. Inside
:func:`estimator_timer`, that factory is wrapped so that the estimator it
returns is a :class:`TimedEstimator`: a transparent proxy that forwards
every call and attribute to the real estimator and adds up the wall time
(``time.perf_counter``) of its ``predict`` and ``update`` calls. The numbers
of the run are untouched (the same methods run on the same inputs).

The wrapper is installed once for all threads that are inside a timer
(reference counted) and only proxies estimators built by a thread that is
inside one; other callers of ``make_estimator`` get the plain estimator.

Batched estimators. ``simulate_many`` runs the SRUKF, UKF and EKF as *one*
batched filter for all its runs (``t2biped.sim.make_batch_estimator``, also
wrapped here): a :class:`TimedBatchEstimator` times each batched
``predict``/``update`` call and charges every run that was active in it an
equal share, the call's time divided by the number of active runs. The
probe then holds one per-run view (:class:`RunShare`) per run of the batch,
so ``probe.estimators[b]`` is run b's estimator time as before (for B = 1,
the time of the filter itself).

If ``simulate`` one day records the time itself (``record.meta`` key
``estimator_time_s``), prefer that; this module is the stand-in.
"""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager
from typing import Any, Iterator

__all__ = ["TimedEstimator", "TimedBatchEstimator", "RunShare", "TimerProbe", "estimator_timer"]

_local = threading.local()
_lock = threading.Lock()
_state: dict[str, Any] = {"depth": 0, "original": None, "wrapper": None,
                          "original_batch": None, "wrapper_batch": None}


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
        import numpy as np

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
    """Collects the estimators built while a timer is active in this thread."""

    def __init__(self) -> None:
        self.estimators: list[Any] = []   # TimedEstimator or RunShare, one per run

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


def _make_wrapper(original):
    def make_estimator(*args: Any, **kwargs: Any) -> Any:
        estimator = original(*args, **kwargs)
        probe = getattr(_local, "probe", None)
        if estimator is None or probe is None:
            return estimator
        timed = TimedEstimator(estimator)
        probe.estimators.append(timed)
        return timed

    make_estimator.__wrapped__ = original  # type: ignore[attr-defined]
    make_estimator.__doc__ = original.__doc__
    return make_estimator


def _make_batch_wrapper(original):
    def make_batch_estimator(*args: Any, **kwargs: Any) -> Any:
        estimator = original(*args, **kwargs)
        probe = getattr(_local, "probe", None)
        if estimator is None or probe is None:
            return estimator
        timed = TimedBatchEstimator(estimator)
        probe.estimators.extend(RunShare(timed, b) for b in range(estimator.n_runs))
        return timed

    make_batch_estimator.__wrapped__ = original  # type: ignore[attr-defined]
    make_batch_estimator.__doc__ = original.__doc__
    return make_batch_estimator


@contextmanager
def estimator_timer() -> Iterator[TimerProbe]:
    """Context in which ``simulate``'s estimator is timed; yields the probe."""
    from .. import sim

    with _lock:
        if _state["depth"] == 0:
            _state["original"] = sim.make_estimator
            _state["wrapper"] = _make_wrapper(sim.make_estimator)
            sim.make_estimator = _state["wrapper"]
            _state["original_batch"] = sim.make_batch_estimator
            _state["wrapper_batch"] = _make_batch_wrapper(sim.make_batch_estimator)
            sim.make_batch_estimator = _state["wrapper_batch"]
        _state["depth"] += 1
    probe = TimerProbe()
    previous = getattr(_local, "probe", None)
    _local.probe = probe
    try:
        yield probe
    finally:
        _local.probe = previous
        with _lock:
            _state["depth"] -= 1
            if _state["depth"] == 0:
                if sim.make_estimator is _state["wrapper"]:
                    sim.make_estimator = _state["original"]
                if sim.make_batch_estimator is _state["wrapper_batch"]:
                    sim.make_batch_estimator = _state["original_batch"]
                _state["original"] = _state["wrapper"] = None
                _state["original_batch"] = _state["wrapper_batch"] = None
