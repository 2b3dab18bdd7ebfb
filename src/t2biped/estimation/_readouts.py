"""What a filterpy user reads and calls on every filter beside predict and update: the whole-sequence
``batch_filter``, the smoothers' inputs, and the innovation read-outs ``y``, ``S`` (innovation
covariance), ``SI``, ``mahalanobis``, ``log_likelihood``, ``likelihood``, each from the last update's
innovation r and the lower Cholesky factor L of its covariance (S = L L^T).
:class:`t2biped.estimation.base.Estimator` inherits them.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import ParameterError, ShapeError
from ._linalg import solve_lower

__all__ = ["FilterpyReadouts"]


class FilterpyReadouts:
    """batch_filter and the innovation read-outs, on an Estimator's own state (a mixin)."""

    def batch_filter(self, zs: Any, us: Any = None, Rs: Any = None,
                     dts: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Filter a whole sequence: for each k, ``predict`` then ``update(zs[k])``.

        ``zs``: N measurements (``None`` for a missing one: the prior is kept,
        as ``update(None)`` does). ``us``, ``Rs``, ``dts``: optional sequences
        of N inputs, measurement covariances and time steps (``dts`` only for
        filters built with ``dt``), each used in step k. Returns
        ``(xs, Ps)``, shapes (N, n) and (N, n, n): the estimate after step k.
        The filter is left at the last step, as after the loop by hand.
        """
        xs, Ps = [], []
        for _ in self._iter_batch(zs, us, Rs, dts):
            xs.append(self.x)
            Ps.append(self.P)
        return np.array(xs).reshape(-1, self._n), np.array(Ps).reshape(-1, self._n, self._n)

    def _iter_batch(self, zs: Any, us: Any, Rs: Any, dts: Any) -> Iterator[int]:
        """Run predict/update over a sequence, yielding k after step k (see :meth:`batch_filter`)."""
        try:
            zs = list(zs)
        except TypeError as exc:
            raise ParameterError(f"{self.name}.batch_filter: zs must be a sequence of measurements") from exc
        N = len(zs)
        seqs = []
        for v, name in ((us, "us"), (Rs, "Rs"), (dts, "dts")):
            v = [None] * N if v is None else ([v] * N if np.isscalar(v) else list(v))
            if len(v) != N:
                raise ShapeError(f"{self.name}.batch_filter: {name} has {len(v)} entries, zs has {N}")
            seqs.append(v)
        us_, Rs_, dts_ = seqs
        for k in range(N):
            kw: dict[str, Any] = {} if dts_[k] is None else {"dt": dts_[k]}
            if us_[k] is not None:
                kw["u"] = us_[k]
            self.predict(**kw)
            if Rs_[k] is None:
                self.update(zs[k])
            else:
                self.update(zs[k], R=Rs_[k])  # type: ignore[call-arg]
            yield k

    def _smoother_inputs(self, xs: Any, Ps: Any, Qs: Any, dts: Any, us: Any, square: str = "Ps"
                         ) -> tuple[np.ndarray, np.ndarray, list[Any], list[Any], list[Any]]:
        """Validated (xs, Ps, Qs, dts, us) of an RTS smoother; the k-th entries describe step k-1 -> k."""
        xs = np.array(xs, dtype=float)
        Ps = np.array(Ps, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != self._n or xs.shape[0] < 1:
            raise ShapeError(f"{self.name}.rts_smoother: xs must have shape (N, {self._n}), got {xs.shape}")
        N = xs.shape[0]
        if Ps.shape != (N, self._n, self._n):
            raise ShapeError(f"{self.name}.rts_smoother: {square} must have shape ({N}, {self._n}, {self._n}), "
                             f"got {Ps.shape}")
        if not (np.isfinite(xs).all() and np.isfinite(Ps).all()):
            raise ParameterError(f"{self.name}.rts_smoother: xs or {square} contain NaN or inf")

        def seq(v: Any, name: str) -> list[Any]:
            if v is None:
                return [None] * N
            if np.isscalar(v):
                return [v] * N
            v = list(v)
            if len(v) != N:
                raise ShapeError(f"{self.name}.rts_smoother: {name} has {len(v)} entries, xs has {N}")
            return v

        return xs, Ps, seq(Qs, "Qs"), seq(dts, "dts"), seq(us, "us")

    # --- a known deterministic map of the state ------------------------------

    def _set_innovation(self, r: np.ndarray, Ly: np.ndarray) -> None:
        """Keep the last update's residual r = z - z^ and a lower root Ly of its covariance."""
        self._innovation = (r, Ly)
        self._innov_cache = {}

    def _innov(self, key: str, make: Callable[[np.ndarray, np.ndarray], Any], before: Any) -> Any:
        if self._innovation is None:
            return before
        if key not in self._innov_cache:
            val = make(*self._innovation)
            if isinstance(val, np.ndarray):
                val.flags.writeable = False
            self._innov_cache[key] = val
        return self._innov_cache[key]

    @property
    def y(self) -> np.ndarray:
        """Residual (innovation) of the last update, z - h(x^-) (zeros before any), as filterpy's ``y``."""
        return self._innov("y", lambda r, L: r.copy(), np.zeros(self._m))

    @property
    def S(self) -> np.ndarray:
        """Innovation covariance Pyy = cov(z - z^) of the last update (m, m), as filterpy's ``S``.

        (The SRUKF's root of P, formerly ``S``, is :attr:`SRUKF.sqrtP`.)
        """
        return self._innov("S", lambda r, L: L @ L.T, np.zeros((self._m, self._m)))

    @property
    def SI(self) -> np.ndarray:
        """Inverse of :attr:`S`, from its Cholesky factor (two triangular solves)."""
        def make(r: np.ndarray, L: np.ndarray) -> np.ndarray:
            Li = solve_lower(L, np.eye(self._m))
            return Li.T @ Li
        return self._innov("SI", make, np.zeros((self._m, self._m)))

    def _whitened(self, r: np.ndarray, L: np.ndarray) -> np.ndarray:
        return solve_lower(L, r)

    @property
    def mahalanobis(self) -> float:
        r"""Mahalanobis distance of the last residual, :math:`\sqrt{y^T S^{-1} y} = |L^{-1} y|` (S = L L^T)."""
        return self._innov("mahalanobis", lambda r, L: float(np.linalg.norm(self._whitened(r, L))), 0.0)

    @property
    def log_likelihood(self) -> float:
        r"""Log-likelihood of the last measurement, :math:`\log N(y; 0, S)`.

        :math:`-\tfrac12 (m \log 2\pi + 2 \sum_i \log L_{ii} + |L^{-1} y|^2)` with
        S = L L^T (before any update: log of the smallest float, as filterpy).
        """
        def make(r: np.ndarray, L: np.ndarray) -> float:
            w = self._whitened(r, L)
            return float(-0.5 * (self._m * math.log(2 * math.pi) + 2.0 * np.log(np.abs(np.diagonal(L))).sum()
                                 + w @ w))
        return self._innov("log_likelihood", make, math.log(sys.float_info.min))

    @property
    def likelihood(self) -> float:
        """exp(:attr:`log_likelihood`), floored at the smallest float (filterpy's convention)."""
        if self._innovation is None:
            return sys.float_info.min
        return max(math.exp(self.log_likelihood), sys.float_info.min)
