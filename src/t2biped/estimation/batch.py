r"""Estimators vectorized over B independent runs (Monte Carlo lockstep).

:class:`BatchSRUKF`, :class:`BatchUKF` and :class:`BatchEKF` run B
independent copies of :class:`~.srukf.SRUKF`, :class:`~.ukf.UKF` and
:class:`~.ekf.EKF` -- same model, same Q and R, different data per run --
with one call of the process model per :meth:`~BatchEstimator.predict`
for all runs and all sigma points, ``f(X (B (2n+1), n), U (B (2n+1), nu))``,
and stacked linear algebra (one ``np.linalg.qr`` / Cholesky / solve on
(B, ., .) arrays per equation) instead of a Python loop over runs. Run b
gives the same numbers as a single-run filter fed run b's data (tested to
1e-12 in ``tests/test_estimation_batch.py``; the kernels differ, so not
bit for bit).

Batch-size invariance: run b's numbers are bit for bit the same at any
batch size B and any position b, and with any other runs masked
(``tests/test_estimation_batch_invariance.py``), which the lockstep loop
of :func:`t2biped.sim.simulate_many` relies on. Everything is per matrix:
stacked ``np.matmul`` on 3-D arrays (one BLAS call per matrix), stacked
LAPACK gufuncs (QR, Cholesky, eigh), one triangular BLAS solve per matrix
(:mod:`._batch_linalg`), elementwise arithmetic; the process model must be
per-state invariant too (``BipedProcess`` is). Never a 2-D product over
the stacked rows of several runs.

:meth:`~BatchEstimator.relabel` ``(g, J, mask)`` is the batched
:meth:`~.base.Estimator.relabel` of a support exchange.

Life cycle::

    flt = BatchSRUKF(f, h, Q, R, x0, P0)   # x0 (B, n) (or (n,) with n_runs=B); P0 (n, n) or (B, n, n)
    flt.active = mask                      # (B,) bool: False runs are left untouched (default: all)
    flt.predict(U)                         # U (B, nu), (nu,) shared, or None
    flt.update(Y)                          # Y (B, m); None skips all runs
    flt.x, flt.P                           # (B, n), (B, n, n); x_prior, P_prior, x_post, P_post
    flt.n_recoveries                       # (B,) int per run (also n_predicts, n_updates, ...)

Masked runs: a run with ``active[b] == False`` keeps its state, read-outs
and counters, its rows of ``U`` and ``Y`` are ignored (they may be NaN),
and it costs nothing in the model call and the linear algebra (the active
runs are gathered; with every run active there is no gather).

Failures. As for the single filters, each step computes into locals and
commits only at the end. A step in which some runs' results are NaN/inf
(or a measurement row is non-finite under ``nonfinite_measurement="raise"``)
raises :class:`BatchStepError` (a ``ValueError``) whose ``runs`` attribute
lists the offending run indices, and commits *nothing*: the caller may mark
those runs inactive and repeat the step. A Cholesky factorization or
downdate that loses positive definiteness is recovered for the affected
runs only and counted in their ``n_recoveries``. With
``nonfinite_measurement="skip"`` a non-finite row of ``Y`` skips that run's
update only (counted in ``n_skipped_updates``).

The process model must accept per-state inputs ``u`` of shape (N, nu)
when ``U`` is given per run (``t2biped.dynamics.BipedProcess`` does); a
1-D ``U`` is passed unchanged, as the single filters pass ``u``.

Particle filter: not vectorized yet. Run B :class:`~.pf.ParticleFilter`
instances side by side (one per seed); their draws come from per-run
generators, so a batched PF would need B generator calls per step anyway.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Literal

import numpy as np

from ..errors import ParameterError, ShapeError
from ._batch_linalg import (BatchCholeskyUpdateError, cholupdate_batch, chol_lower_batch,
                            nearest_pd_cholesky_batch, qr_r_batch, solve_lower_batch, solve_upper_batch)
from .base import NumericalError, as_covariance, as_sqrt
from .ekf import FD_REL_STEP
from .sigma_points import merwe_weights, sigma_offsets

__all__ = ["BatchEstimator", "BatchSRUKF", "BatchUKF", "BatchEKF", "BatchStepError", "jacobian_per_run"]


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


class BatchEstimator:
    """Common part of the batched filters: checks, masking, commits, read-outs.

    Parameters
    ----------
    f, h : callables
        Batched models as for the single filters: ``f(X (N, n), u) -> (N, n)``,
        ``h(X (N, n)) -> (N, m)``.
    Q, R : (n, n), (m, m) arrays
        Noise covariances, shared by all runs.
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
        self._Q, self._sqrtQ = as_covariance(Q, n, "Q")
        self._R, self._sqrtR = as_covariance(R, None, "R")
        self._m = self._R.shape[0]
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
        """Process noise covariance (n, n), shared by the runs."""
        return self._Q

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance (m, m), shared by the runs."""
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


class BatchSRUKF(_BatchSigmaPoints):
    r"""B square-root UKFs in lockstep (:class:`~.srukf.SRUKF`, van der Merwe and Wan 2001).

    Parameters: those of :class:`BatchEstimator`, and ``alpha``, ``beta``,
    ``kappa``, ``w0_in_qr`` as for :class:`~.srukf.SRUKF`. Per step, for the
    S active runs (all arrays stacked over runs)::

        X  = x + E S^T                         (S, 2n+1, n)    eq. 4-5
        X* = f(X, U)                           one call on S (2n+1) states
        x^- = Wm X*;  S^- = qr{[sqrt(Wc) (X* - x^-); sqrt(Q)^T]}   (one stacked QR; eq. 17-20)
        update (W0c >= 0 folded): one stacked QR of the joint pre-array
            [sqrt(Wc) [Y - y^, X - x^-]; [sqrt(R)^T, 0]] -> [[Sy, 0], [K Sy, S]]  (eq. 22-27)
        otherwise: QR + rank-1 cholupdate, two triangular solves and the m-column
            downdate S S^T - U U^T, batched with per-run recovery (:func:`cholupdate_batch`).

    Attributes: ``x`` (B, n), ``S``/``S_prior``/``S_post`` (B, n, n) lower
    roots with non-negative diagonals, ``P`` etc. (B, n, n), ``K`` (B, n, m)
    (gain of each run's last update; NaN before its first), counters (B,).
    """

    name = "BatchSRUKF"

    def __init__(self, f: Callable, h: Callable, Q: Any, R: Any, x0: Any, P0: Any = None,
                 alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0, *, S0: Any = None,
                 n_runs: int | None = None, w0_in_qr: bool = True,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise") -> None:
        super().__init__(f, h, Q, R, x0, P0, S0=S0, n_runs=n_runs, nonfinite_measurement=nonfinite_measurement)
        self._setup_weights(alpha, beta, kappa)
        w = self.weights
        self.w0_in_qr = bool(w0_in_qr)
        self._fold_w0 = self.w0_in_qr and w.Wc0 >= 0.0
        self._Wc0 = w.Wc0
        n = self._n
        scale = np.full(2 * n + 1, math.sqrt(w.Wi))
        scale[0] = math.sqrt(w.Wc0) if self._fold_w0 else 0.0
        self._qr_scale = scale[:, None] if self._fold_w0 else scale[1:, None]
        self._rows = 2 * n + (1 if self._fold_w0 else 0)
        # per-run K (literal update) or its factors (Sy^T, (K Sy)^T) (joint update), NaN until updated
        self._K: np.ndarray | None = None
        self._K_factors = (np.full((self._B, self._m, self._m), np.nan),
                           np.full((self._B, self._m, n), np.nan))
        if not self._fold_w0:
            self._K = np.full((self._B, n, self._m), np.nan)

    def _initial_cov(self, P0: np.ndarray, S0: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(S0)

    def _to_P(self, S: np.ndarray) -> np.ndarray:
        return S @ _T(S)

    def _relabel_cov(self, J: np.ndarray, cov: np.ndarray) -> np.ndarray:
        # as SRUKF._relabel_cov: (J S)(J S)^T = R^T R, R the triangle of the QR of (J S)^T
        return np.ascontiguousarray(self._normalized(_T(qr_r_batch(np.ascontiguousarray(_T(J @ cov))))))

    @staticmethod
    def _normalized(S: np.ndarray) -> np.ndarray:
        d = np.diagonal(S, axis1=1, axis2=2)
        return S * np.where(d < 0.0, -1.0, 1.0)[:, None, :]

    @property
    def S(self) -> np.ndarray:
        """Lower roots (B, n, n) of :attr:`P`, non-negative diagonals."""
        return self._normalized(self._cov)

    @property
    def S_prior(self) -> np.ndarray:
        """Lower roots of :attr:`P_prior`."""
        return self._normalized(self._cov_prior)

    @property
    def S_post(self) -> np.ndarray:
        """Lower roots of :attr:`P_post`."""
        return self._normalized(self._cov_post)

    @property
    def K(self) -> np.ndarray:
        """Kalman gains (B, n, m) of each run's last update (NaN for runs never updated).

        With the joint-QR update only the factors Sy^T, (K Sy)^T are kept per
        run; K = (K Sy) Sy^-1 is formed here, on access."""
        if self._K is None:
            Sy_t, Kb_t = self._K_factors
            K = np.full((self._B, self._n, self._m), np.nan)
            done = np.flatnonzero(np.isfinite(Sy_t).all(axis=(1, 2)))
            if done.size:
                K[done] = _T(solve_upper_batch(Sy_t[done], Kb_t[done]))     # K^T = Sy^-T Kb^T
            K.flags.writeable = False
            self._K = K
        return self._K

    def _sqrt_cov(self, D: np.ndarray, noise_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roots (S, d, d) of sum_i Wc_i D_i D_i^T + N for stacked deviations D (S, 2n+1, d);
        and the per-run recovery flags of the W0c cholupdate (eq. 19-20 / 24-25)."""
        S, _, d = D.shape
        rows = self._rows
        A = np.empty((S, rows + d, d))
        if self._fold_w0:
            np.multiply(D, self._qr_scale, out=A[:, :rows])
        else:
            np.multiply(D[:, 1:], self._qr_scale, out=A[:, :rows])
        A[:, rows:] = noise_t
        L = _T(qr_r_batch(A))
        if self._fold_w0:
            return L, np.zeros(S, dtype=bool)
        return cholupdate_batch(L, D[:, 0, :], self._Wc0)

    def predict(self, U: Any = None) -> None:
        """Time update of the active runs; ``U`` (B, nu), (nu,) or None."""
        idx = self._index()
        if idx is not None and idx.size == 0:
            return
        x, S = self._take(self._x, idx), self._take(self._cov, idx)
        _, X = self._sigma(x, S)
        Xf = self._eval_f(X, self._inputs(U, idx, X.shape[1]))      # one call for every run and point
        x_new = _batch_mean(Xf, self.weights.Wm)
        try:
            S_new, rec = self._sqrt_cov(Xf - x_new[:, None, :], self._sqrtQ.T)
        except BatchCholeskyUpdateError as exc:
            self._raise_from(exc, idx, "predict", Xf, "f(X, u)")
        self._check_rows("predict", idx, x_new, S_new, Xf, "f(X, u)")
        self._commit_prior(idx, x_new, S_new, rec)

    def update(self, Y: Any) -> None:
        """Measurement update of the active runs with ``Y`` (B, m); None skips them all."""
        idx = self._index()
        if idx is not None and idx.size == 0:
            return
        idx, Ya, skipped = self._measurements(Y, idx)
        if idx is not None and idx.size == 0:
            self._commit_post(idx, np.empty((0, self._n)), np.empty((0, self._n, self._n)),
                              np.zeros(0, dtype=np.int64), skipped)
            return
        x, S = self._take(self._x, idx), self._take(self._cov, idx)
        Dx, X = self._sigma(x, S)
        Yh = self._eval_h(X)
        y_hat = _batch_mean(Yh, self.weights.Wm)
        e = Ya - y_hat
        m, rows = self._m, self._rows
        try:
            if self._fold_w0:
                # Joint pre-array (see SRUKF._correct_joint): [[Sy^T, Kb^T], [0, S^T]] from one QR.
                A = np.zeros((len(x), rows + m, m + self._n))
                np.multiply(Yh - y_hat[:, None, :], self._qr_scale, out=A[:, :rows, :m])
                np.multiply(Dx, self._qr_scale, out=A[:, :rows, m:])
                A[:, rows:, :m] = self._sqrtR.T
                Rt = qr_r_batch(A)
                Sy_t, Kb_t = Rt[:, :m, :m], Rt[:, :m, m:]
                z = solve_lower_batch(_T(Sy_t), e[:, :, None])          # Sy^-1 (y - y^); Sy^T = Sy_t
                x_new = x + (_T(z) @ Kb_t)[:, 0, :]                     # x + Kb Sy^-1 (y - y^)
                S_new = _T(Rt[:, m:, m:])
                rec = np.zeros(len(x), dtype=bool)
                K = None
            else:
                Dy = Yh - y_hat[:, None, :]
                Sy, rec_y = self._sqrt_cov(Dy, self._sqrtR.T)
                Z = self._M_xy @ Dy                                     # Pxy = S Z
                Vt = solve_lower_batch(Sy, _T(Z))                       # V^T = Sy^-1 Z^T
                Ut = Vt @ _T(S)                                         # U^T = Sy^-1 Pxy^T
                Kt = solve_upper_batch(_T(Sy), Ut)                      # K^T = Sy^-T U^T
                x_new = x + (e[:, None, :] @ Kt)[:, 0, :]
                S_new, rec_d = cholupdate_batch(S, _T(Ut), -1.0, V=_T(Vt))   # S S^T - U U^T
                rec = rec_y.astype(np.int64) + rec_d
                K = _T(Kt)
        except BatchCholeskyUpdateError as exc:
            self._raise_from(exc, idx, "update", Yh, "h(X)")
        self._check_rows("update", idx, x_new, S_new, Yh, "h(X)")
        sel = slice(None) if idx is None else idx
        if K is None:
            Sy_all, Kb_all = (a.copy() for a in self._K_factors)
            Sy_all[sel], Kb_all[sel] = Sy_t, Kb_t
            self._K_factors, self._K = (Sy_all, Kb_all), None
        else:
            Kall = self._K.copy()
            Kall[sel] = K
            Kall.flags.writeable = False
            self._K = Kall
        self._commit_post(idx, x_new, S_new, rec, skipped)


class BatchUKF(_BatchSigmaPoints):
    """B full-covariance UKFs in lockstep (:class:`~.ukf.UKF`); same equations, stacked.

    Parameters: those of :class:`BatchEstimator` and ``alpha``, ``beta``,
    ``kappa``. Attributes: ``x`` (B, n), ``P`` (B, n, n), ``K`` (B, n, m),
    counters (B,). A covariance whose Cholesky fails is re-factored from its
    projection onto the positive-definite cone for that run only.
    """

    name = "BatchUKF"

    def __init__(self, f: Callable, h: Callable, Q: Any, R: Any, x0: Any, P0: Any = None,
                 alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0, *, S0: Any = None,
                 n_runs: int | None = None, nonfinite_measurement: Literal["raise", "skip"] = "raise") -> None:
        super().__init__(f, h, Q, R, x0, P0, S0=S0, n_runs=n_runs, nonfinite_measurement=nonfinite_measurement)
        self._setup_weights(alpha, beta, kappa)
        self.K = np.full((self._B, self._n, self._m), np.nan)

    @staticmethod
    def _sqrt(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stacked Cholesky factors and per-run recovery flags (PD projection where it fails)."""
        L, ok = chol_lower_batch(P)
        if ok.all():
            return L, np.zeros(len(P), dtype=bool)
        bad = np.flatnonzero(~ok)
        fin = np.isfinite(P[bad]).all(axis=(1, 2))
        good_bad = bad[fin]
        if good_bad.size:
            L[good_bad] = nearest_pd_cholesky_batch(P[good_bad])
        rec = np.zeros(len(P), dtype=bool)
        rec[good_bad] = True
        return L, rec

    def predict(self, U: Any = None) -> None:
        """Time update of the active runs; ``U`` (B, nu), (nu,) or None."""
        idx = self._index()
        if idx is not None and idx.size == 0:
            return
        x, P = self._take(self._x, idx), self._take(self._cov, idx)
        S, rec = self._sqrt(P)
        _, X = self._sigma(x, S)
        Xf = self._eval_f(X, self._inputs(U, idx, X.shape[1]))
        x_new = _batch_mean(Xf, self.weights.Wm)
        D = Xf - x_new[:, None, :]
        P_new = _T(D) @ (self._Wc_col * D) + self._Q
        P_new = 0.5 * (P_new + _T(P_new))
        self._check_rows("predict", idx, x_new, P_new, Xf, "f(X, u)")
        self._commit_prior(idx, x_new, P_new, rec)

    def update(self, Y: Any) -> None:
        """Measurement update of the active runs with ``Y`` (B, m); None skips them all."""
        idx = self._index()
        if idx is not None and idx.size == 0:
            return
        idx, Ya, skipped = self._measurements(Y, idx)
        if idx is not None and idx.size == 0:
            self._commit_post(idx, np.empty((0, self._n)), np.empty((0, self._n, self._n)),
                              np.zeros(0, dtype=np.int64), skipped)
            return
        x, P = self._take(self._x, idx), self._take(self._cov, idx)
        S, rec = self._sqrt(P)
        _, X = self._sigma(x, S)
        Yh = self._eval_h(X)
        y_hat = _batch_mean(Yh, self.weights.Wm)
        Dy = Yh - y_hat[:, None, :]
        WDy = self._Wc_col * Dy
        Pyy = _T(Dy) @ WDy + self._R
        Pxy = S @ (self._E.T @ WDy)                                   # X_i - x = (E S^T)_i exactly
        Ly, rec_y = self._sqrt(Pyy)
        Ut = solve_lower_batch(Ly, _T(Pxy))                           # Ly^-1 Pxy^T
        Kt = solve_upper_batch(_T(Ly), Ut)                            # K^T = Ly^-T Ly^-1 Pxy^T
        x_new = x + ((Ya - y_hat)[:, None, :] @ Kt)[:, 0, :]
        P_new = P - _T(Ut) @ Ut                                       # P - K Pyy K^T
        P_new = 0.5 * (P_new + _T(P_new))
        self._check_rows("update", idx, x_new, P_new, Yh, "h(X)")
        K = self.K.copy()
        K[slice(None) if idx is None else idx] = _T(Kt)
        self.K = K
        self._commit_post(idx, x_new, P_new, rec.astype(np.int64) + rec_y, skipped)


def jacobian_per_run(jac: Callable[..., np.ndarray], takes_input: bool = True) -> Callable[..., np.ndarray]:
    """Batched Jacobian from a single-state one -- the per-run fallback (a Python loop over runs).

    ``takes_input=True``: ``jac(x (n,), u) -> (r, n)`` becomes
    ``J(X (S, n), U) -> (S, r, n)`` with ``U`` (S, nu), (nu,) or None (for
    ``F_jac``); ``takes_input=False``: ``jac(x) -> (r, n)`` becomes
    ``J(X (S, n)) -> (S, r, n)`` (for ``H_jac``). Prefer a natively batched
    Jacobian, or the batched finite differences (omit the Jacobian).
    """
    if not takes_input:
        def batched_h(X: np.ndarray) -> np.ndarray:
            return np.array([jac(xb) for xb in X])
        return batched_h

    def batched_f(X: np.ndarray, U: Any) -> np.ndarray:
        if U is None or np.ndim(U) == 1:
            return np.array([jac(xb, U) for xb in X])
        return np.array([jac(xb, ub) for xb, ub in zip(X, U)])
    return batched_f


class BatchEKF(BatchEstimator):
    """B extended Kalman filters in lockstep (:class:`~.ekf.EKF`; Joseph-form update).

    Parameters: those of :class:`BatchEstimator`, and

    F_jac : callable ``F_jac(X (S, n), U) -> (S, n, n)``, optional
        *Batched* state Jacobian of ``f`` at the S active runs' means (``U``
        as passed to the model: (S, nu), (nu,) or None). Wrap a single-state
        Jacobian with :func:`jacobian_per_run`.
    H_jac : callable ``H_jac(X (S, n)) -> (S, m, n)``, optional
        Batched measurement Jacobian.
    fd_step : float, optional
        Relative central-difference step (default ``FD_REL_STEP``) of the
        finite-difference Jacobians used when F_jac / H_jac are omitted: the
        nominal and 2n perturbed states of every run in *one* model call.
    """

    name = "BatchEKF"

    def __init__(self, f: Callable, h: Callable, Q: Any, R: Any, x0: Any, P0: Any = None,
                 F_jac: Callable | None = None, H_jac: Callable | None = None, *, S0: Any = None,
                 n_runs: int | None = None, fd_step: float | None = None,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise") -> None:
        for nm, jac in (("F_jac", F_jac), ("H_jac", H_jac)):
            if jac is not None and not callable(jac):
                raise ParameterError(f"BatchEKF: {nm} must be callable or None")
        step = FD_REL_STEP if fd_step is None else float(fd_step)
        if not (np.isfinite(step) and 0.0 < step < 1.0):
            raise ParameterError(f"BatchEKF: fd_step must be in (0, 1), got {fd_step}")
        self.F_jac, self.H_jac, self.fd_step = F_jac, H_jac, step
        super().__init__(f, h, Q, R, x0, P0, S0=S0, n_runs=n_runs, nonfinite_measurement=nonfinite_measurement)
        self._I = np.eye(self._n)

    def _fd_points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stacked rows [x, x + h_j e_j, x - h_j e_j] (S, 2n+1, n) and steps h (S, n)."""
        S, n = x.shape
        h = self.fd_step * np.maximum(1.0, np.abs(x))
        h = (x + h) - x
        X = np.repeat(x[:, None, :], 2 * n + 1, axis=1)
        j = np.arange(n)
        X[:, 1 + j, j] += h
        X[:, 1 + n + j, j] -= h
        return X, h

    def _value_and_jac(self, x: np.ndarray, evaluate: Callable[[np.ndarray], np.ndarray],
                       jac: Callable[[np.ndarray], np.ndarray] | None, rows: int,
                       what: str) -> tuple[np.ndarray, np.ndarray]:
        S, n = x.shape
        if jac is None:
            X, h = self._fd_points(x)
            Y = evaluate(X)                                            # (S, 2n+1, r): one model call
            J = _T((Y[:, 1:n + 1] - Y[:, n + 1:]) / (2.0 * h[:, :, None]))
            return Y[:, 0].copy(), np.ascontiguousarray(J)
        value = evaluate(x[:, None, :])[:, 0].copy()
        J = np.asarray(jac(x), dtype=float)
        if J.shape != (S, rows, n):
            raise ShapeError(f"BatchEKF: {what} returned shape {J.shape}, expected ({S}, {rows}, {n})")
        if not np.isfinite(J).all():
            runs = np.flatnonzero(~np.isfinite(J).all(axis=(1, 2)))
            raise BatchStepError(f"BatchEKF: {what} returned NaN or inf (rows {runs.tolist()} of the active "
                                 "runs); nothing committed", runs)
        return value, J

    def predict(self, U: Any = None) -> None:
        """Time update of the active runs; ``U`` (B, nu), (nu,) or None."""
        idx = self._index()
        if idx is not None and idx.size == 0:
            return
        x, P = self._take(self._x, idx), self._take(self._cov, idx)
        reps = 1 if self.F_jac is not None else 2 * self._n + 1
        Uf = self._inputs(U, idx, reps)                               # U for the one model call
        jac = None if self.F_jac is None else (lambda X: self.F_jac(X, Uf))
        x_new, F = self._value_and_jac(x, lambda X: self._eval_f(X, Uf), jac, self._n, "F_jac(X, U)")
        P_new = F @ P @ _T(F) + self._Q
        P_new = 0.5 * (P_new + _T(P_new))
        self._check_rows("predict", idx, x_new, P_new)
        self._commit_prior(idx, x_new, P_new, np.zeros(len(x), dtype=np.int64))

    def update(self, Y: Any) -> None:
        """Measurement update of the active runs with ``Y`` (B, m); None skips them all."""
        idx = self._index()
        if idx is not None and idx.size == 0:
            return
        idx, Ya, skipped = self._measurements(Y, idx)
        if idx is not None and idx.size == 0:
            self._commit_post(idx, np.empty((0, self._n)), np.empty((0, self._n, self._n)),
                              np.zeros(0, dtype=np.int64), skipped)
            return
        x, P = self._take(self._x, idx), self._take(self._cov, idx)
        y_hat, H = self._value_and_jac(x, self._eval_h, self.H_jac, self._m, "H_jac(X)")
        PHt = P @ _T(H)
        Pyy = H @ PHt + self._R
        Ly, ok = chol_lower_batch(Pyy)
        rec = np.zeros(len(x), dtype=np.int64)
        if not ok.all():
            bad = np.flatnonzero(~ok & np.isfinite(Pyy).all(axis=(1, 2)))
            if bad.size:
                Ly[bad] = nearest_pd_cholesky_batch(Pyy[bad])
                rec[bad] = 1
        Kt = solve_upper_batch(_T(Ly), solve_lower_batch(Ly, _T(PHt)))    # K^T = Pyy^-1 H P
        K = _T(Kt)
        x_new = x + ((Ya - y_hat)[:, None, :] @ Kt)[:, 0, :]
        A = self._I - K @ H
        KSr = K @ self._sqrtR
        P_new = A @ P @ _T(A) + KSr @ _T(KSr)                               # Joseph form
        P_new = 0.5 * (P_new + _T(P_new))
        self._check_rows("update", idx, x_new, P_new)
        self._commit_post(idx, x_new, P_new, rec, skipped)
