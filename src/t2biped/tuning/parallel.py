"""Map callables that evaluate one DE generation in parallel.

:func:`t2biped.tuning.optimizer.optimize` takes ``workers=``, a callable
``map(func, iterable) -> sequence`` with the semantics of the built-in
``map`` (results in input order). DE with ``updating='deferred'`` builds a
whole trial population, maps the objective over it, then selects, so the
result cannot depend on which worker ran which member or when it finished,
only on the order of the returned values, which every map here keeps.

* :class:`JoblibMap`: a joblib/loky process pool on this machine.
* :class:`DaskMap`: the workers of a ``distributed.Client``.
* :func:`population_map`: the map of a runner
  :class:`~t2biped.experiments.runner.Backend` (serial, joblib or Dask),
  as a context manager that owns the Dask session.

The objective must be picklable (a module-level function or an object such
as :class:`~t2biped.tuning.objective.Objective`).
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator

from t2biped.errors import ParameterError
from t2biped.experiments.runner import Backend, _DaskSession
from t2biped.experiments.watchdog import Watched

# Imports inside functions are lazy on purpose: joblib loads only for a parallel run.

__all__ = ["JoblibMap", "DaskMap", "population_map"]

MapCallable = Callable[[Callable[[Any], Any], Iterable[Any]], list]


class JoblibMap:
    """``map`` on a joblib pool of ``n_jobs`` processes (loky), in order."""

    def __init__(self, n_jobs: int = 2, backend: str = "loky") -> None:
        if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:

            raise ParameterError(f"JoblibMap.n_jobs must be an integer >= 1, got {n_jobs!r}")
        self.n_jobs = n_jobs
        self.backend = backend

    def __call__(self, func: Callable[[Any], Any], iterable: Iterable[Any]) -> list:

        from joblib import Parallel, delayed


        task = Watched(func, os.getpid())  # the workers end themselves if this process dies
        return list(Parallel(n_jobs=self.n_jobs, backend=self.backend)(delayed(task)(x) for x in iterable))

    def __repr__(self) -> str:
        return f"JoblibMap(n_jobs={self.n_jobs})"


class DaskMap:
    """``map`` on the workers of a ``distributed.Client``, in order."""

    def __init__(self, client: Any) -> None:
        self.client = client

    def __call__(self, func: Callable[[Any], Any], iterable: Iterable[Any]) -> list:
        futures = self.client.map(func, list(iterable), pure=False)
        return list(self.client.gather(futures))

    def __repr__(self) -> str:
        return f"DaskMap({self.client!r})"


@contextmanager
def population_map(backend: Any = None) -> Iterator[MapCallable]:
    """The map of a runner ``Backend`` (None or jobs=1: the built-in map).

    With a Dask backend the client (and the LocalCluster it starts, for
    ``dask_local``) lives for the ``with`` block.
    """

    backend = Backend(jobs=1) if backend is None else backend
    if not isinstance(backend, Backend):

        raise ParameterError(f"backend must be a t2biped.experiments.runner.Backend, got {type(backend).__name__}")
    if backend.kind == "serial":
        yield lambda func, xs: list(map(func, xs))
    elif backend.kind == "joblib":
        yield JoblibMap(backend.n_jobs)
    else:
        with _DaskSession(backend) as session:
            yield DaskMap(session.client)
