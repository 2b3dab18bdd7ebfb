"""Shared machinery of the estimators batched over runs (:mod:`.batch`):
the common base with its masks, commits and read-outs, and the sigma-point
base of the batched SRUKF and UKF.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Literal

import numpy as np

from ..errors import ParameterError, ShapeError
from ._batch_linalg import BatchCholeskyUpdateError
from .base import NumericalError, as_covariance, as_sqrt
from .sigma_points import merwe_weights, sigma_offsets

__all__ = ["BatchEstimator", "BatchStepError"]


class BatchStepError(NumericalError):
    """A batched step failed for some runs (``runs``: their indices); nothing was committed."""

    def __init__(self, message: str, runs: Any) -> None:
        super().__init__(message)
        self.runs = np.asarray(runs, dtype=int)


def _T(A: np.ndarray) -> np.ndarray:
    """Transpose of the last two axes (a view)."""
    return np.swapaxes(A, -1, -2)


def _batch_mean(Y: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    """:func:`~.sigma_points.unscented_mean` for stacked rows ``Y`` (S, 2n+1, d) -> (S, d)."""
    if Wm[0] >= 0.0:
        return Wm @ Y
    Y0 = Y[:, 0, :]
    return Y0 + Wm[1:] @ (Y[:, 1:, :] - Y0[:, None, :])



def _run_covariances(M: Any, n: int | None, B: int, name: str, *,
                     definite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """:func:`as_covariance` of one matrix shared by the runs, or of a (B, d, d) stack, one per
    run (each checked alone, so a bad one is named by its run); returns (matrices, lower roots)."""
    arr = np.asarray(M, dtype=float) if isinstance(M, np.ndarray) else None
    if arr is None or arr.ndim != 3:
        return as_covariance(M, n, name, definite=definite)
    if arr.shape[0] != B:
        raise ShapeError(f"per-run {name} must have shape ({B}, d, d), one per run; got {arr.shape}")
    pairs = [as_covariance(arr[b], n, f"{name}[{b}]", definite=definite) for b in range(B)]
    return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])


class BatchEstimator:
    """Common part of the batched filters: checks, masking, commits, read-outs.

    Parameters
    ----------
    f, h : callables
        Batched models as for the single filters: ``f(X (N, n), u) -> (N, n)``,
        ``h(X (N, n)) -> (N, m)``.
    Q, R : (n, n), (m, m) arrays, or (B, n, n), (B, m, m) stacks
        Noise covariances, shared by all runs or one per run (a lockstep batch
        whose runs differ in their noise levels or reading); a run's numbers
        are the same either way.
    x0 : (B, n) or (n,) array
        Initial means; a 1-D ``x0`` is used for every run and needs ``n_runs``.
    P0, S0 : (n, n) or (B, n, n) arrays
        Initial covariance or its square root (exactly one of them).
    n_runs : int, optional
        B, when ``x0`` is 1-D (must match ``x0.shape[0]`` otherwise).
    nonfinite_measurement : {"raise", "skip"}
        What :meth:`update` does with a non-finite row of ``Y``.
    """

    name = "BatchEstimator"

    def __init__(self, f: Callable, h: Callable, Q: Any, R: Any, x0: Any, P0: Any = None, *,
                 S0: Any = None, n_runs: int | None = None,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise") -> None:
        if not callable(f):
            raise ParameterError(f"{self.name}: f must be callable f(X, u) -> (N, n)")
        if not callable(h):
            raise ParameterError(f"{self.name}: h must be callable h(X) -> (N, m)")
        if nonfinite_measurement not in ("raise", "skip"):
            raise ParameterError(f"nonfinite_measurement must be 'raise' or 'skip', got {nonfinite_measurement!r}")
        self.f, self.h, self.nonfinite_measurement = f, h, nonfinite_measurement
        x0 = self._as_states(x0, n_runs)
        self._B, self._n = B, n = x0.shape
        self._Q, self._sqrtQ = _run_covariances(Q, n, B, "Q")
        self._R, self._sqrtR = _run_covariances(R, None, B, "R", definite=True)
        for a in (self._Q, self._sqrtQ, self._R, self._sqrtR):   # fixed: read-only
            a.flags.writeable = False
        self._m = self._R.shape[-1]
        if (P0 is None) == (S0 is None):
            raise ParameterError(f"{self.name}: give exactly one of P0 (covariance) and S0 (its square root)")
        P0, S0 = self._as_initial_cov(P0, S0)
        self._active = np.ones(B, dtype=bool)
        self.n_predicts = np.zeros(B, dtype=np.int64)
        self.n_updates = np.zeros(B, dtype=np.int64)
        self.n_skipped_updates = np.zeros(B, dtype=np.int64)
        self.n_recoveries = np.zeros(B, dtype=np.int64)
        x0.flags.writeable = False
        cov0 = self._initial_cov(P0, S0)
        cov0.flags.writeable = False
        self._x = self._x_prior = self._x_post = x0
        self._cov = self._cov_prior = self._cov_post = cov0

    # --- construction checks -------------------------------------------------
    def _as_states(self, x0: Any, n_runs: int | None) -> np.ndarray:
        try:
            arr = np.array(x0, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"x0 must be an array of numbers: {exc}") from exc
        if n_runs is not None and (isinstance(n_runs, bool) or int(n_runs) != n_runs or n_runs < 1):
            raise ParameterError(f"n_runs must be a positive integer, got {n_runs!r}")
        if arr.ndim == 1 and arr.size:
            if n_runs is None:
                raise ShapeError(f"x0 has shape {arr.shape}: give x0 of shape (B, n) or pass n_runs=B")
            arr = np.repeat(arr[None, :], int(n_runs), axis=0)
        if arr.ndim != 2 or 0 in arr.shape:
            raise ShapeError(f"x0 must have shape (B, n) or (n,), got {arr.shape}")
        if n_runs is not None and arr.shape[0] != n_runs:
            raise ShapeError(f"x0 has {arr.shape[0]} rows but n_runs = {n_runs}")
        if not np.isfinite(arr).all():
            raise ParameterError("x0 contains NaN or inf")
        return arr

    def _as_initial_cov(self, P0: Any, S0: Any) -> tuple[np.ndarray, np.ndarray]:
        """(P0, S0) stacks (B, n, n), validated like the single filters (per run if stacked)."""
        B, n = self._B, self._n
        name, M = ("P0", P0) if P0 is not None else ("S0", S0)
        try:
            arr = np.array(M, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{name} must be a matrix of numbers: {exc}") from exc
        if arr.shape not in ((n, n), (B, n, n)):
            raise ShapeError(f"{name} must have shape ({n}, {n}) or ({B}, {n}, {n}), got {arr.shape}")
        mats = [arr] if arr.ndim == 2 else list(arr)
        Ps, Ss = [], []
        for b, Mb in enumerate(mats):
            label = name if arr.ndim == 2 else f"{name}[{b}]"
            if P0 is not None:
                Pb, Sb = as_covariance(Mb, n, label)
            else:
                Sb = as_sqrt(Mb, n, label)
                Pb = Sb @ Sb.T
            Ps.append(Pb)
            Ss.append(Sb)
        P, S = np.array(Ps), np.array(Ss)
        if arr.ndim == 2:
            P, S = np.repeat(P, B, axis=0), np.repeat(S, B, axis=0)
        return P, S

    def _initial_cov(self, P0: np.ndarray, S0: np.ndarray) -> np.ndarray:
        """The stored covariance representation from the validated stacks (default P0)."""
        return P0

    # --- read-outs -----------------------------------------------------------------
    @property
    def n_runs(self) -> int:
        """Number of runs B."""
        return self._B

    @property
    def dim_x(self) -> int:
        """State dimension n."""
        return self._n

    @property
    def dim_z(self) -> int:
        """Measurement dimension m."""
        return self._m

    @property
    def Q(self) -> np.ndarray:
        """Process noise covariance: (n, n) shared by the runs, or (B, n, n) one per run."""
        return self._Q

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance: (m, m) shared by the runs, or (B, m, m) one per run."""
        return self._R

    @property
    def active(self) -> np.ndarray:
        """(B,) bool mask of the runs that :meth:`predict` and :meth:`update` advance (a copy)."""
        return self._active.copy()

    @active.setter
    def active(self, mask: Any) -> None:
        arr = np.asarray(mask)
        if arr.shape != (self._B,) or arr.dtype != bool:
            raise ShapeError(f"{self.name}: active must be a bool array of shape ({self._B},), "
                             f"got {arr.dtype} {arr.shape}")
        self._active = arr.copy()

    def _to_P(self, cov: np.ndarray) -> np.ndarray:
        return cov

    @property
    def x(self) -> np.ndarray:
        """Latest means (B, n) (a posteriori after update, a priori after predict)."""
        return self._x

    @property
    def P(self) -> np.ndarray:
        """Covariances (B, n, n) of :attr:`x`."""
        return self._to_P(self._cov)

    @property
    def x_prior(self) -> np.ndarray:
        """A priori means (B, n) from each run's last predict (x0 before any)."""
        return self._x_prior

    @property
    def P_prior(self) -> np.ndarray:
        """A priori covariances (B, n, n)."""
        return self._to_P(self._cov_prior)

    @property
    def x_post(self) -> np.ndarray:
        """A posteriori means (B, n) from each run's last update (x0 before any)."""
        return self._x_post

    @property
    def P_post(self) -> np.ndarray:
        """A posteriori covariances (B, n, n)."""
        return self._to_P(self._cov_post)

    # --- masking, inputs, model calls -----------------------------------------
    def _index(self) -> np.ndarray | None:
        """Indices of the active runs, or None if every run is active (no gather)."""
        return None if self._active.all() else np.flatnonzero(self._active)

    @staticmethod
    def _take(a: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        return a if idx is None else a[idx]

    @staticmethod
    def _noise(a: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        """A noise matrix (Q, R or a root) for the gathered runs: the shared (d, d) one as is,
        a per-run (B, d, d) stack gathered (it broadcasts against the runs' stacks either way)."""
        return a if a.ndim == 2 or idx is None else a[idx]

    def _runs(self, idx: np.ndarray | None, local: np.ndarray) -> np.ndarray:
        """Global run indices of the gathered rows ``local``."""
        return local if idx is None else idx[local]

    def _inputs(self, U: Any, idx: np.ndarray | None, reps: int) -> Any:
        """``U`` for the model call on ``reps`` states per active run (None / 1-D passed as is)."""
        if U is None:
            return None
        U = np.asarray(U, dtype=float)
        if U.ndim == 1:
            return U
        if U.ndim != 2 or U.shape[0] != self._B:
            raise ShapeError(f"{self.name}.predict: U must have shape ({self._B}, nu) or (nu,), got {U.shape}")
        return np.repeat(self._take(U, idx), reps, axis=0)

    def _eval_f(self, X: np.ndarray, U: Any) -> np.ndarray:
        """One model call on the stacked states X (S, p, n) -> (S, p, n)."""
        S, p, n = X.shape
        Y = np.asarray(self.f(X.reshape(S * p, n), U), dtype=float)
        if Y.shape != (S * p, n):
            raise ShapeError(f"{self.name}.predict: f(X, u) returned shape {Y.shape}, expected {(S * p, n)}")
        return Y.reshape(S, p, n)

    def _eval_h(self, X: np.ndarray) -> np.ndarray:
        """One model call on the stacked states X (S, p, n) -> (S, p, m)."""
        S, p, n = X.shape
        Y = np.asarray(self.h(X.reshape(S * p, n)), dtype=float)
        if Y.shape != (S * p, self._m):
            raise ShapeError(f"{self.name}.update: h(X) returned shape {Y.shape}, expected {(S * p, self._m)}")
        return Y.reshape(S, p, self._m)

    def _measurements(self, Y: Any, idx: np.ndarray | None) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
        """(index of the runs to update or None = all, their rows of Y, runs to skip)."""
        act = np.flatnonzero(self._active) if idx is not None else np.arange(self._B)
        if Y is None:
            return np.empty(0, dtype=int), np.empty((0, self._m)), act
        try:
            Y = np.asarray(Y, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.name}.update: Y is not numeric: {exc}") from exc
        if Y.shape != (self._B, self._m):
            raise ShapeError(f"{self.name}.update: Y must have shape ({self._B}, {self._m}), got {Y.shape}")
        Ya = self._take(Y, idx)
        finite = np.isfinite(Ya).all(axis=1)
        if finite.all():
            return idx, Ya, np.empty(0, dtype=int)
        bad = self._runs(idx, np.flatnonzero(~finite))
        if self.nonfinite_measurement == "raise":
            raise BatchStepError(f"{self.name}.update: measurement rows of runs {bad.tolist()} contain NaN or inf "
                                 "(pass nonfinite_measurement='skip' to skip such updates); nothing committed", bad)
        keep = act[finite]
        return keep, Ya[finite], bad

    def _check_rows(self, step: str, idx: np.ndarray | None, x: np.ndarray, cov: np.ndarray,
                    model_out: np.ndarray | None = None, what: str = "") -> None:
        """Raise BatchStepError naming the runs whose new x or covariance is not finite."""
        if math.isfinite(np.add.reduce(x, axis=None) + np.add.reduce(cov, axis=None)):
            return
        bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(cov).all(axis=(1, 2)))
        if model_out is not None and not np.isfinite(model_out).all():
            badm = ~np.isfinite(model_out).all(axis=(1, 2))
            runs = self._runs(idx, np.flatnonzero(badm | bad))
            raise BatchStepError(f"{self.name}.{step}: {what} returned NaN or inf for runs {runs.tolist()}; "
                                 "nothing committed", runs)
        runs = self._runs(idx, np.flatnonzero(bad))
        raise BatchStepError(f"{self.name}.{step}: result contains NaN or inf for runs {runs.tolist()}; "
                             "nothing committed", runs)

    def _raise_from(self, exc: BatchCholeskyUpdateError, idx: np.ndarray | None, step: str,
                    model_out: np.ndarray, what: str) -> None:
        """Re-raise a NaN met in a batched cholupdate as a BatchStepError naming the runs."""
        runs = self._runs(idx, exc.runs)
        blame = what if not np.isfinite(model_out[exc.runs]).all() else "the step"
        raise BatchStepError(f"{self.name}.{step}: {blame} produced NaN or inf for runs {runs.tolist()}; "
                             "nothing committed", runs) from exc

    def _merge(self, old: np.ndarray, idx: np.ndarray | None, new: np.ndarray) -> np.ndarray:
        if idx is None:
            out = np.ascontiguousarray(new)
        else:
            out = old.copy()
            out[idx] = new
        out.flags.writeable = False
        return out

    def _commit_prior(self, idx: np.ndarray | None, x: np.ndarray, cov: np.ndarray, rec: np.ndarray) -> None:
        if idx is None:
            self._x = self._x_prior = self._merge(self._x, idx, x)
            self._cov = self._cov_prior = self._merge(self._cov, idx, cov)
        else:   # masked runs keep both their current estimate and their last prior
            self._x, self._x_prior = self._merge(self._x, idx, x), self._merge(self._x_prior, idx, x)
            self._cov, self._cov_prior = self._merge(self._cov, idx, cov), self._merge(self._cov_prior, idx, cov)
        sel = slice(None) if idx is None else idx
        self.n_predicts[sel] += 1
        self.n_recoveries[sel] += rec

    def _commit_post(self, idx: np.ndarray | None, x: np.ndarray, cov: np.ndarray, rec: np.ndarray,
                     skipped: np.ndarray) -> None:
        """Commit updated runs ``idx`` (None = all); ``skipped`` runs get posterior = current."""
        x_all = self._merge(self._x, idx, x)
        cov_all = self._merge(self._cov, idx, cov)
        if skipped.size:
            # a skipped run's posterior is its current estimate; the updated runs' is new
            xp, cp = self._x_post.copy(), self._cov_post.copy()
            xp[skipped], cp[skipped] = self._x[skipped], self._cov[skipped]
            if idx is None or len(idx):
                sel = slice(None) if idx is None else idx
                xp[sel], cp[sel] = x_all[sel], cov_all[sel]
            xp.flags.writeable = cp.flags.writeable = False
            self._x_post, self._cov_post = xp, cp
            self.n_skipped_updates[skipped] += 1
        elif idx is None:
            self._x_post, self._cov_post = x_all, cov_all
        else:
            xp, cp = self._x_post.copy(), self._cov_post.copy()
            xp[idx], cp[idx] = x_all[idx], cov_all[idx]
            xp.flags.writeable = cp.flags.writeable = False
            self._x_post, self._cov_post = xp, cp
        self._x, self._cov = x_all, cov_all
        sel = slice(None) if idx is None else idx
        self.n_updates[sel] += 1
        self.n_recoveries[sel] += rec

    # --- support exchange ----------------------------------------------------
    def relabel(self, g: Any, jacobian: Any, mask: Any = None) -> None:
        r"""Carry the estimates of the runs in ``mask`` across known maps (per run).

        The batched :meth:`~.base.Estimator.relabel`: for every run b with
        ``mask[b]`` (default: the active runs), mean :math:`\hat x_b \leftarrow
        g_b(\hat x_b)` and covariance :math:`P_b \leftarrow J_b P_b J_b^T`
        (the SRUKF keeps a lower root: the triangle of the QR of
        :math:`(J_b S_b)^T`, non-negative diagonal); prior, posterior and
        current read-outs of those runs all become the mapped estimate. Other
        runs are untouched.

        ``g``: one callable ``g(x (n,)) -> (n,)`` for every run, or a sequence
        of B callables (entries of runs outside ``mask`` may be None).
        ``jacobian``: (B, n, n) array or a sequence of B (n, n) arrays (None
        outside ``mask``). A mapped run with NaN/inf raises
        :class:`BatchStepError` naming it, and nothing is committed.
        """
        B, n = self._B, self._n
        sel = self._active.copy() if mask is None else np.asarray(mask)
        if sel.shape != (B,) or sel.dtype != bool:
            raise ShapeError(f"{self.name}.relabel: mask must be a bool array of shape ({B},), "
                             f"got {sel.dtype} {sel.shape}")
        idx = np.flatnonzero(sel)
        if idx.size == 0:
            return
        if callable(g):
            gs = [g] * B
        else:
            gs = list(g)
            if len(gs) != B:
                raise ShapeError(f"{self.name}.relabel: g must be a callable or {B} callables, got {len(gs)}")
        if isinstance(jacobian, np.ndarray) and jacobian.ndim == 3:
            Js = jacobian
        else:
            Js = list(jacobian)
            if len(Js) != B:
                raise ShapeError(f"{self.name}.relabel: jacobian must hold {B} matrices, got {len(Js)}")
        J = np.empty((idx.size, n, n))
        x = np.empty((idx.size, n))
        for i, b in enumerate(idx):
            Jb = np.asarray(Js[b], dtype=float)
            if Jb.shape != (n, n):
                raise ShapeError(f"{self.name}.relabel: jacobian of run {b} must be ({n}, {n}), got {Jb.shape}")
            if not callable(gs[b]):
                raise ParameterError(f"{self.name}.relabel: g of run {b} is not callable")
            xb = np.asarray(gs[b](np.array(self._x[b])), dtype=float)
            if xb.shape != (n,):
                raise ShapeError(f"{self.name}.relabel: g(x) of run {b} must have shape ({n},), got {xb.shape}")
            J[i], x[i] = Jb, xb
        cov = self._relabel_cov(J, self._cov[idx])
        bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(cov).all(axis=(1, 2)))
        if bad.any():
            runs = idx[bad]
            raise BatchStepError(f"{self.name}.relabel: result contains NaN or inf for runs {runs.tolist()}; "
                                 "nothing committed", runs)
        full = idx.size == B
        self._x = self._x_prior = self._x_post = self._merge(self._x, None if full else idx, x)
        self._cov = self._cov_prior = self._cov_post = self._merge(self._cov, None if full else idx, cov)

    def _relabel_cov(self, J: np.ndarray, cov: np.ndarray) -> np.ndarray:
        """Stored covariances (S, n, n) mapped by the stacked J (P -> J P J^T)."""
        P = J @ cov @ _T(J)
        return 0.5 * (P + _T(P))

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(B={self._B}, n={self._n}, m={self._m}, "
                f"active={int(self._active.sum())}, recoveries={int(self.n_recoveries.sum())})")


class _BatchSigmaPoints(BatchEstimator):
    """Shared sigma-point set-up of the batched SRUKF and UKF."""

    def _setup_weights(self, alpha: float, beta: float, kappa: float) -> None:
        self.weights = w = merwe_weights(self._n, alpha, beta, kappa)
        self._E = sigma_offsets(self._n, w.gamma)
        self._Wc_col = np.ascontiguousarray(w.Wc[:, None])
        self._M_xy = np.ascontiguousarray(self._E.T * w.Wc)

    def _sigma(self, x: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deviations Dx = E S^T (S, 2n+1, n) and sigma points X = x + Dx (eq. 4-5, per run)."""
        Dx = self._E @ _T(S)
        return Dx, Dx + x[:, None, :]
