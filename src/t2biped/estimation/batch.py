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
when ``U`` is given per run (``t2biped.dynamics.process.BipedProcess`` does); a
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
from .batch_base import BatchEstimator, BatchStepError, _BatchSigmaPoints, _batch_mean, _T
from .ekf import FD_REL_STEP

__all__ = ["BatchEstimator", "BatchSRUKF", "BatchUKF", "BatchEKF", "BatchStepError", "jacobian_per_run"]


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
    def sqrtP(self) -> np.ndarray:
        """Same as :attr:`S`, under the single-run :class:`~t2biped.estimation.SRUKF`'s name."""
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
            S_new, rec = self._sqrt_cov(Xf - x_new[:, None, :], _T(self._noise(self._sqrtQ, idx)))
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
                A[:, rows:, :m] = _T(self._noise(self._sqrtR, idx))
                Rt = qr_r_batch(A)
                Sy_t, Kb_t = Rt[:, :m, :m], Rt[:, :m, m:]
                z = solve_lower_batch(_T(Sy_t), e[:, :, None])          # Sy^-1 (y - y^); Sy^T = Sy_t
                x_new = x + (_T(z) @ Kb_t)[:, 0, :]                     # x + Kb Sy^-1 (y - y^)
                S_new = _T(Rt[:, m:, m:])
                rec = np.zeros(len(x), dtype=bool)
                K = None
            else:
                Dy = Yh - y_hat[:, None, :]
                Sy, rec_y = self._sqrt_cov(Dy, _T(self._noise(self._sqrtR, idx)))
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
        P_new = _T(D) @ (self._Wc_col * D) + self._noise(self._Q, idx)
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
        Pyy = _T(Dy) @ WDy + self._noise(self._R, idx)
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
        P_new = F @ P @ _T(F) + self._noise(self._Q, idx)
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
        Pyy = H @ PHt + self._noise(self._R, idx)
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
        KSr = K @ self._noise(self._sqrtR, idx)
        P_new = A @ P @ _T(A) + KSr @ _T(KSr)                               # Joseph form
        P_new = 0.5 * (P_new + _T(P_new))
        self._check_rows("update", idx, x_new, P_new)
        self._commit_post(idx, x_new, P_new, rec, skipped)
