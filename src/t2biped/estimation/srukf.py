r"""Square-root unscented Kalman filter (van der Merwe and Wan, 2001).

R. van der Merwe and E. A. Wan, "The square-root unscented Kalman filter
for state and parameter estimation", ICASSP 2001, Algorithm 3.1 (additive
noise), as used by Wang et al. (2013), Section 3B. The filter propagates
only a lower-triangular square root :math:`S` of the covariance
(:math:`P = S S^T`); it never forms or factors :math:`P`.

Time update (eq. 17-21 of van der Merwe and Wan; ``qr{A}`` is the
triangular factor of the QR decomposition of ``A^T``)::

    X    = [x, x + gamma S, x - gamma S]                      (sigma points, rows)
    X*   = f(X, u)                                            (one batched call)
    x^-  = sum_i Wm_i X*_i
    S^-  = qr{ [ sqrt(W1c) (X*_{1:2n} - x^-),  sqrt(Q) ] }    (QR, one LAPACK call)
    S^-  = cholupdate{ S^-, X*_0 - x^-, W0c }                 (rank-1, either sign)

Measurement update (eq. 22-27). The sigma points are redrawn from
(x^-, S^-) so that Q reaches Pyy and Pxy -- the same convention as
:class:`~t2biped.estimation.ukf.UKF` (and filterpy), which makes the filter
exact on linear-Gaussian models::

    X    = [x^-, x^- + gamma S^-, x^- - gamma S^-],   Y = h(X)
    y^-  = sum_i Wm_i Y_i
    Sy   = qr{ [ sqrt(W1c) (Y_{1:2n} - y^-),  sqrt(R) ] }
    Sy   = cholupdate{ Sy, Y_0 - y^-, W0c }
    Pxy  = sum_i Wc_i (X_i - x^-)(Y_i - y^-)^T
    K    = (Pxy / Sy^T) / Sy                                  (two triangular solves)
    x    = x^- + K (y - y^-)
    U    = K Sy                   (= Pxy / Sy^T: the first solve's result, not recomputed)
    S    = cholupdate{ S^-, U, -1 }                           (downdate by U's m columns)

``sqrt(Q)``, ``sqrt(R)`` are the lower Cholesky factors, computed once.
The cholupdates are :func:`~t2biped.estimation.cholupdate.cholupdate`
(vectorized rank-k modification, no loop over columns or vectors).

Three exact shortcuts, all equal to the equations above in exact arithmetic:

* Joint measurement update (default, whenever W0c >= 0 is folded into the QR,
  see ``w0_in_qr``): Sy, U = K Sy and the downdated S come out of *one* QR
  of the pre-array [sqrt(Wc) [Y - y^, X - x^-]; [sqrt(R), 0]] (the "array
  algorithm", :meth:`SRUKF._correct_joint`), which replaces the QR of eq. 24,
  the two triangular solves of eq. 26 and the m-column downdate of eq. 27
  (measured at n = m = 12: update 30 -> 26 us). K is formed only when read.

* ``w0_in_qr`` (default): when W0c >= 0 (the paper's alpha = 1, beta = 2
  gives W0c = 2), the rank-1 *update* by sqrt(W0c)(X*_0 - x^-) is done by
  appending that row to the QR's input, which the QR triangularizes anyway;
  with ``w0_in_qr=False``, or whenever W0c < 0, the cholupdate is called.
* Since X_i - x^- = +-gamma S^-[:, i] exactly, Pxy = S^- Z with
  Z = sum_i Wc_i e_i (Y_i - y^-)^T; U = K Sy = Pxy Sy^-T is computed as
  S^- (Z Sy^-T), and the downdate's V = (S^-)^-1 U = Z Sy^-T is handed to
  the cholupdate, which so skips its own triangular solve.

Positive definiteness. The unscented covariance is exactly
sum_{i>=1} Wi a_i a_i^T + (beta - alpha^2) Delta Delta^T (a_i = X*_i - X*_0,
Delta = x^- - X*_0), positive semidefinite whenever beta >= alpha^2, so
with the usual parameters a downdate can fail only through rounding (a
negative beta can make it genuinely indefinite). If a downdate would lose
positive definiteness, the factor is recomputed from the full covariance
projected onto the positive-definite cone, and ``n_recoveries`` counts
it; NaN/inf raise and leave the filter unchanged.

The root's column signs are a free gauge (QR leaves them arbitrary); the
read-out :attr:`SRUKF.sqrtP` returns the root with a non-negative diagonal,
i.e. the Cholesky factor of :attr:`P`. (It was called ``S`` before; ``S`` is
now filterpy's innovation covariance Pyy, as in every filter here.)

Hooks (filterpy's names, batched): ``x_mean_fn`` / ``z_mean_fn`` replace the
weighted means, and ``residual_x`` / ``residual_z`` the deviations
``X*_i - x^-`` and ``Y_i - y^-`` that the QR factorizes (so the root is the
root of the covariance of the *wrapped* residuals, as filterpy's P is); the
innovation is ``residual_z(y, y^-)`` and the new mean ``state_add(x^-, K r)``.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Callable, Literal

import numpy as np

from ._linalg import qr_upper, solve_lower, solve_upper, tril_sign_normalized
from .base import (Estimator, MeanFunction, MeasurementFunction, ProcessModel, Residual, _read_only,
                   as_covariance, as_sqrt)
from .cholupdate import CholeskyUpdateError, cholupdate_or_refactor
from .sigma_points import deviations, merwe_weights, sigma_offsets, unscented_mean, ut_mean

__all__ = ["SRUKF"]


class SRUKF(Estimator):
    """Square-root UKF; see the module docstring for the algorithm.

    Parameters
    ----------
    f, h : callables
        Batched process model ``f(X, u)`` (N, n) -> (N, n) and measurement
        model ``h(X)`` (N, n) -> (N, m).
    Q, R : (n, n), (m, m) arrays
        Process and measurement noise covariances: Q symmetric positive semi-definite
        (singular allowed, e.g. ``filterpy.common.Q_discrete_white_noise``), R positive definite.
    x0 : (n,) array
        Initial mean.
    P0 : (n, n) array, optional
        Initial covariance; or give ``S0`` instead (any square root,
        ``P0 = S0 S0^T``; re-triangularized if not lower-triangular).
    alpha, beta, kappa : float
        Scaled-UT parameters (paper: 1, 2, 0; see :mod:`.sigma_points`).
    w0_in_qr : bool
        How the central point's covariance term W0c (X_0 - x)(X_0 - x)^T
        enters the root when W0c >= 0. ``True`` (default): as one more row,
        sqrt(W0c) (X_0 - x), of the QR input -- exactly the rank-1 update of
        van der Merwe's cholupdate{S, X_0 - x, W0c}, done by the QR that is
        computed anyway (two cholupdates fewer per step: ~57 -> ~45 us per
        step at n = 12 in the benchmark). ``False``: the literal rank-1
        :func:`.cholupdate` update (tested to give the same filter).
        A negative W0c (small alpha) always uses the cholupdate *downdate*,
        which no QR can do.
    nonfinite_measurement : {"raise", "skip"}
        What :meth:`update` does with a NaN/inf measurement.
    dt, vectorize, residual_x, residual_z, x_mean_fn, z_mean_fn, state_add
        filterpy's conventions and hooks, as for :class:`~t2biped.estimation.ukf.UKF`
        (module doc: the QR works on the residuals).

    Attributes
    ----------
    sqrtP, sqrtP_prior, sqrtP_post : (n, n) arrays
        Lower-triangular roots of ``P``, ``P_prior``, ``P_post``.
    S, SI, y : arrays
        Innovation covariance, its inverse and the residual of the last
        update (filterpy's meaning).
    K : (n, m) array or None
        Kalman gain of the last update.
    n_recoveries : int
        Cholesky up/downdates that failed and were recomputed from the full
        covariance (also available as ``n_cholupdate_recoveries``).
    """

    name = "SRUKF"

    def __init__(self, f: ProcessModel, h: MeasurementFunction, Q: Any, R: Any, x0: Any,
                 P0: Any = None, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0, *,
                 S0: Any = None, w0_in_qr: bool = True,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise",
                 dt: float | None = None, vectorize: bool = True,
                 residual_x: Residual | None = None, residual_z: Residual | None = None,
                 x_mean_fn: MeanFunction | None = None, z_mean_fn: MeanFunction | None = None,
                 state_add: Callable | None = None) -> None:
        super().__init__(f, h, Q, R, x0, P0, S0=S0, nonfinite_measurement=nonfinite_measurement,
                         dt=dt, vectorize=vectorize, residual_z=residual_z, state_add=state_add)
        self._init_unscented_hooks(residual_x, x_mean_fn, z_mean_fn)
        self.weights = w = merwe_weights(self._n, alpha, beta, kappa)
        self.w0_in_qr = bool(w0_in_qr)
        self._fold_w0 = self.w0_in_qr and w.Wc0 >= 0.0
        self._Wc0 = w.Wc0
        self._E = sigma_offsets(self._n, w.gamma)
        # Pxy = sum_i Wc_i (X_i - x)(Y_i - y^)^T = S (M Dy), M = E^T diag(Wc): X_i - x = (E S^T)_i
        self._M_xy = np.ascontiguousarray(self._E.T * w.Wc)
        # Row scales of the QR input: sqrt(W0c) for the centre row when folded, sqrt(Wi) for the rest.
        scale = np.full(2 * self._n + 1, math.sqrt(w.Wi))
        scale[0] = math.sqrt(w.Wc0) if self._fold_w0 else 0.0
        self._qr_scale = scale[:, None] if self._fold_w0 else scale[1:, None]
        self._K: np.ndarray | None = None
        self._K_factors: tuple[np.ndarray, np.ndarray] | None = None
        self._noise_changed()

    def _noise_changed(self) -> None:
        # QR inputs [sqrt(W) D; sqrt(N)^T] with the constant noise block filled in once.
        rows = 2 * self._n + (1 if getattr(self, "_fold_w0", False) else 0)
        self._rows = rows
        n, m = self._n, self._m
        self._A_x = np.empty((rows + n, n))
        self._A_x[rows:] = self._sqrtQ.T
        self._A_y = np.empty((rows + m, m))
        self._A_y[rows:] = self._sqrtR.T
        # Joint ("array") measurement update when W0c >= 0 is folded (see _correct_joint):
        # [sqrt(W) (Y - y^), sqrt(W) (X - x^-); sqrt(R)^T, 0].
        self._A_j = np.zeros((rows + m, m + n))
        self._A_j[rows:, :m] = self._sqrtR.T

    def _init_state(self, x0: np.ndarray, P0: np.ndarray, S0: np.ndarray) -> None:
        S0 = np.ascontiguousarray(S0)
        x0.flags.writeable = False
        S0.flags.writeable = False
        self._x = self._x_prior = self._x_post = x0
        self._cov = self._cov_prior = self._cov_post = S0

    def _to_P(self, S: np.ndarray) -> np.ndarray:
        return S @ S.T

    def _set_cov(self, P: np.ndarray, L: np.ndarray) -> None:
        self._cov = _read_only(np.ascontiguousarray(L))     # the root; P itself is not kept

    def _relabel_cov(self, J: np.ndarray) -> np.ndarray:
        # (J S)(J S)^T = R^T R for R the triangle of the QR of (J S)^T: the
        # mapped root stays lower-triangular without forming J P J^T.
        return np.ascontiguousarray(tril_sign_normalized(qr_upper(np.ascontiguousarray((J @ self._cov).T)).T))

    @property
    def sqrtP(self) -> np.ndarray:
        """Lower-triangular root of :attr:`P` (non-negative diagonal), P = sqrtP sqrtP^T."""
        return tril_sign_normalized(self._cov)

    @property
    def sqrtP_prior(self) -> np.ndarray:
        """Lower-triangular root of :attr:`P_prior`."""
        return tril_sign_normalized(self._cov_prior)

    @property
    def sqrtP_post(self) -> np.ndarray:
        """Lower-triangular root of :attr:`P_post`."""
        return tril_sign_normalized(self._cov_post)

    @property
    def S_prior(self) -> np.ndarray:
        """Deprecated alias of :attr:`sqrtP_prior` (``S`` is now the innovation covariance)."""
        warnings.warn("SRUKF.S_prior is deprecated: use sqrtP_prior (S is now filterpy's innovation "
                      "covariance)", DeprecationWarning, stacklevel=2)
        return self.sqrtP_prior

    @property
    def S_post(self) -> np.ndarray:
        """Deprecated alias of :attr:`sqrtP_post`."""
        warnings.warn("SRUKF.S_post is deprecated: use sqrtP_post (S is now filterpy's innovation "
                      "covariance)", DeprecationWarning, stacklevel=2)
        return self.sqrtP_post

    @property
    def n_cholupdate_recoveries(self) -> int:
        """Alias of ``n_recoveries``: cholupdates redone from the full covariance."""
        return self.n_recoveries

    def _sqrt_cov(self, D: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, int]:
        """Root of sum_i Wc_i D_i D_i^T + N from deviations D (2n+1, d).

        ``A`` is the QR buffer whose last d rows hold sqrt(N)^T. QR of [sqrt(Wi) D_{1:2n}; sqrt(N)^T] (eq. 19/24), then
        cholupdate with W0c D_0 (eq. 20/25) -- or, if W0c >= 0 and
        ``w0_in_qr``, QR of [sqrt(W0c) D_0; sqrt(Wi) D_{1:2n}; sqrt(N)^T] alone.
        """
        rows = self._rows
        if self._fold_w0:
            np.multiply(D, self._qr_scale, out=A[:rows])
            return qr_upper(A).T, 0
        np.multiply(D[1:], self._qr_scale, out=A[:rows])
        S = qr_upper(A).T
        S, rec = cholupdate_or_refactor(S, D[0], self._Wc0)
        return S, int(rec)

    def predict(self, u: Any = None, dt: float | None = None, fx: Callable | None = None,
                **fx_args: Any) -> None:
        """Time update (module doc); sets ``x_prior``, ``sqrtP_prior`` (and ``x``, ``sqrtP``).

        ``fx``, ``dt`` and ``fx_args`` as for :meth:`UKF.predict <t2biped.estimation.ukf.UKF.predict>`.
        """
        caller = None if (dt is None and fx is None and not fx_args and self.dt is None) \
            else self._f_caller(u, dt, fx, fx_args)
        X = self._E @ self._cov.T                            # sigma points (2n+1, n) ...
        X += self._x                                         # ... x + gamma [0, S, -S]^T
        Xf = self._eval_f(X, u, check_finite=False, caller=caller)   # one batched model call
        try:
            x = unscented_mean(Xf, self.weights.Wm) if self.x_mean_fn is None \
                else ut_mean(Xf, self.weights.Wm, self.x_mean_fn)
            D = Xf - x if self.residual_x is None else deviations(Xf, x, self.residual_x)
            S, rec = self._sqrt_cov(D, self._A_x)
        except CholeskyUpdateError:
            self._diagnose("predict", Xf, "f(X, u)")         # NaN from the model: say so
            raise
        self._check_result("predict", x, S, Xf, "f(X, u)")   # S = R^T: Fortran-ordered, fine
        self.n_recoveries += rec
        self._commit_prior(x, S)

    @property
    def K(self) -> np.ndarray | None:
        """Kalman gain (n, m) of the last update, K = Pxy Pyy^-1 (``None`` before any).

        Computed on first access (the joint-QR update does not need it)."""
        if self._K is None and self._K_factors is not None:
            Sy_t, Kbar_t = self._K_factors                   # Sy^T (upper), (K Sy)^T
            self._K = np.ascontiguousarray(solve_upper(Sy_t, Kbar_t).T)   # K^T = Sy^-T (K Sy)^T
            self._K.flags.writeable = False
        return self._K

    def update(self, z: Any, R: Any = None, hx_args: Any = (), *, hx: Callable | None = None,
               **hx_kwargs: Any) -> None:
        """Measurement update with ``z`` (m,) (a scalar if m = 1); ``None`` (or NaN under "skip") skips it.

        ``R`` (this update's noise), ``hx``, ``hx_args``, ``hx_kwargs`` as for
        :meth:`UKF.update <t2biped.estimation.ukf.UKF.update>`; an ``R`` override
        goes into copies of the QR buffers, the filter's own R is untouched.
        """
        y = self._measurement(z)
        if y is None:
            self._skip_update()
            return
        caller = None if (hx is None and not hx_kwargs and type(hx_args) is tuple and not hx_args) \
            else self._h_caller(hx, hx_args, hx_kwargs)
        sqrtR = None if R is None else self._update_R(R)[1]
        x, S = self._x, self._cov
        Dx = self._E @ S.T                                   # X - x^- = gamma [0, S, -S]^T, exactly
        X = Dx + x                                           # sigma points, redrawn from (x^-, S^-)
        Y = self._eval_h(X, check_finite=False, caller=caller)
        try:
            if self.z_mean_fn is None and self.residual_z is None:   # the plain path
                y_hat = unscented_mean(Y, self.weights.Wm)
                Dy, r = Y - y_hat, y - y_hat                 # innovation r = z - z^ (filterpy's y)
            else:
                y_hat = ut_mean(Y, self.weights.Wm, self.z_mean_fn)
                Dy, r = deviations(Y, y_hat, self.residual_z), self._residual_z1(y, y_hat)
            if self._fold_w0:
                x_new, S_new, K_factors, rec, Ly = self._correct_joint(x, Dx, Dy, r, sqrtR)
                K = None
            else:
                x_new, S_new, K, rec, Ly = self._correct(x, S, Dy, r, sqrtR)
                K_factors = None
        except CholeskyUpdateError:
            self._diagnose("update", Y, "h(X)")
            raise
        self._check_result("update", x_new, S_new, Y, "h(X)")
        self.n_recoveries += rec
        self._K, self._K_factors = K, K_factors
        self._set_innovation(r, Ly)
        self._commit_post(x_new, S_new)

    def _correct_joint(self, x: np.ndarray, Dx: np.ndarray, Dy: np.ndarray, r: np.ndarray,
                       sqrtR: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray], int, np.ndarray]:
        r"""Measurement update (eq. 22-27) as one QR of the joint pre-array (W0c >= 0).

        With all weights non-negative the columns sqrt(Wc_i) [Y_i - y^; X_i - x^-]
        and [sqrt(R); 0] are a square root of the joint covariance
        [[Pyy, Pyx], [Pxy, Pxx]] (Pxx = S^- S^-T exactly, since the sigma-point
        deviations are +-gamma S^-). Lower-triangularizing it (one QR of the
        transposed pre-array, the "array algorithm" of Kailath, Sayed and
        Hassibi 2000, sec. 12.3) gives

            [[Sy, 0], [Kb, S]],   Sy Sy^T = Pyy,  Kb = Pxy Sy^-T = K Sy,
            S S^T = Pxx - Kb Kb^T = S^- S^-T - K Pyy K^T,

        i.e. eq. 24-27 of van der Merwe and Wan (Sy, U = K Sy and the downdated
        S) in one factorization, with no downdate that could fail.
        x = x^- + K r = x^- + Kb (Sy^-1 r), r = y - y^: one triangular solve.
        ``Dy`` are the (residual) deviations Y_i - y^, ``sqrtR`` an override of
        the filter's root of R for this update (a copy of the buffer is used).
        Returns (x, S, (Sy^T, Kb^T) for the lazy K, recoveries = 0, Sy).
        """
        m, rows = self._m, self._rows
        A = self._A_j
        if sqrtR is not None:
            A = A.copy()
            A[rows:, :m] = sqrtR.T
        np.multiply(Dy, self._qr_scale, out=A[:rows, :m])
        np.multiply(Dx, self._qr_scale, out=A[:rows, m:])
        Rt = qr_upper(A)                                     # upper (m + n, m + n) = [[Sy^T, Kb^T], [0, S^T]]
        Sy_t, Kb_t = Rt[:m, :m], Rt[:m, m:]
        x_new = self._state_add1(x, solve_upper(Sy_t, r, trans=True) @ Kb_t) if self.state_add is not None \
            else x + solve_upper(Sy_t, r, trans=True) @ Kb_t   # x + Kb (Sy^-1 r)
        return x_new, Rt[m:, m:].T, (Sy_t, Kb_t), 0, Sy_t.T

    def _correct(self, x: np.ndarray, S: np.ndarray, Dy: np.ndarray, r: np.ndarray,
                 sqrtR: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
        """Measurement-update arithmetic (eq. 22-27) with the literal downdate; returns (x, S, K, recoveries, Sy)."""
        A = self._A_y
        if sqrtR is not None:
            A = A.copy()
            A[self._rows:] = sqrtR.T
        Sy, rec_y = self._sqrt_cov(Dy, A)
        # Pxy = sum_i Wc_i (X_i - x)(Y_i - y^)^T = S Z, since X_i - x = (E S^T)_i exactly.
        Z = self._M_xy @ Dy
        # K = (Pxy / Sy^T) / Sy: two triangular solves; the first gives U = K Sy = Pxy Sy^-T.
        # It is done as U = S (Z Sy^-T): then V = S^-1 U = Z Sy^-T, the vectors the
        # core-matrix downdate needs, come without a third solve.
        Vt = solve_lower(Sy, Z.T)                            # V^T = Sy^-1 Z^T
        Ut = Vt @ S.T                                        # U^T = Sy^-1 Pxy^T
        K = solve_lower(Sy, Ut, trans=True).T                # K^T = Sy^-T U^T
        x_new = x + K @ r if self.state_add is None else self._state_add1(x, K @ r)
        S_new, rec = cholupdate_or_refactor(S, Ut.T, -1.0, V=Vt.T)   # S S^T - U U^T
        K = np.ascontiguousarray(K)
        K.flags.writeable = False
        return x_new, np.ascontiguousarray(S_new), K, rec_y + int(rec), Sy

    # --- whole sequences ---------------------------------------------------------
    def batch_filter(self, zs: Any, us: Any = None, Rs: Any = None, dts: Any = None,
                     return_sqrt: bool = False):
        """:meth:`Estimator.batch_filter`; with ``return_sqrt``, also the lower roots
        (N, n, n) of the Ps, for :meth:`rts_smoother_sqrt`: ``(xs, Ps, sqrtPs)``."""
        if not return_sqrt:
            return super().batch_filter(zs, us, Rs, dts)
        xs, Ps, roots = [], [], []
        for _ in self._iter_batch(zs, us, Rs, dts):
            xs.append(self.x)
            Ps.append(self.P)
            roots.append(self.sqrtP)
        return np.array(xs), np.array(Ps), np.array(roots)

    def rts_smoother(self, xs: Any, Ps: Any, Qs: Any = None, dts: Any = None,
                     us: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The unscented RTS smoother in square-root form, on covariances.

        Each ``Ps[k]`` is factored (Cholesky; :func:`.psd_sqrt` if singular),
        then :meth:`rts_smoother_sqrt` runs; returns ``(xs, Ps, Ks)`` as
        :meth:`UKF.rts_smoother <t2biped.estimation.ukf.UKF.rts_smoother>`
        (equal to it to rounding). Pass the roots to :meth:`rts_smoother_sqrt`
        directly (``batch_filter(..., return_sqrt=True)``) to never form a P.
        """
        xs, Ps, _, _, _ = self._smoother_inputs(xs, Ps, Qs, dts, us)
        roots = np.array([as_covariance(P, self._n, f"Ps[{k}]")[1] for k, P in enumerate(Ps)])
        xs_s, S_s, Ks = self.rts_smoother_sqrt(xs, roots, Qs, dts, us)
        return xs_s, S_s @ np.swapaxes(S_s, 1, 2), Ks

    def rts_smoother_sqrt(self, xs: Any, sqrtPs: Any, Qs: Any = None, dts: Any = None,
                          us: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Square-root unscented RTS smoother (Sarkka 2008, in the QR form of van der Merwe and Wan 2001).

        Works on lower roots S_k (P_k = S_k S_k^T) and returns smoothed lower
        roots: no covariance is formed or subtracted, so the smoothed
        covariances are positive semi-definite by construction, however
        ill-conditioned. Backwards for k = N-2 .. 0, with the sigma
        deviations :math:`D_i = (E S_k^T)_i = X_i - x_k` (D_0 = 0) and
        :math:`F_i = \mathrm{res}_x(f(X_i), x^-)`::

            x^-   = sum_i Wm_i f(X_i)
            S^-   = qr{ [sqrt(Wi) F_{1:2n}, sqrt(Q)] },  cholupdate{S^-, F_0, W0c}     (eq. 19-20)
            C     = sum_i Wc_i D_i F_i^T = S_k (E^T diag(Wc) F)
            G     = C (S^- S^-T)^-1                                  (two triangular solves)
            xs_k  = x_k + G res_x(xs_{k+1}, x^-)
            Ss_k  = qr{ [sqrt(Wi) (D_i - G F_i)_{1:2n},  G sqrt(Q),  G Ss_{k+1}] },
                    cholupdate{Ss_k, -G F_0, W0c}

        The last line is Ps_k = P_k + G (Ps_{k+1} - P^-) G^T: the pre-array's
        Gram matrix is P_k - G C^T - C G^T + G (P^- - Q) G^T + G Q G^T
        + G Ps_{k+1} G^T, and G P^- G^T = C G^T = G C^T. With W0c >= 0 (and
        ``w0_in_qr``) the centre term is one more QR row; a negative W0c is
        the cholupdate downdate (a failure is re-factored and counted in
        ``n_recoveries``). Returns ``(xs, sqrtPs, Ks)``.
        """
        xs, S_in, Qs, dts, us = self._smoother_inputs(xs, sqrtPs, Qs, dts, us, square="sqrtPs")
        N, n = xs.shape
        S_in = np.array([as_sqrt(S, n, f"sqrtPs[{k}]") for k, S in enumerate(S_in)])
        xs_s, S_s, Ks = xs.copy(), S_in.copy(), np.zeros((N, n, n))
        rows, w = self._rows, self.weights
        for k in range(N - 2, -1, -1):
            sqrtQ = self._sqrtQ if Qs[k + 1] is None else as_covariance(Qs[k + 1], n, f"Qs[{k + 1}]")[1]
            Sk = S_in[k]
            D = self._E @ Sk.T                                   # X_i - x_k, exactly
            caller = self._f_caller(us[k + 1], dts[k + 1])
            Xf = self._eval_f(D + xs[k], us[k + 1], caller=caller)
            xf = ut_mean(Xf, w.Wm, self.x_mean_fn)
            Fd = deviations(Xf, xf, self.residual_x)
            A = np.empty((rows + n, n))
            A[rows:] = sqrtQ.T
            Sp, rec = self._sqrt_cov(Fd, A)                      # root of P^- (eq. 19-20)
            C = Sk @ (self._M_xy @ Fd)                           # sum_i Wc_i D_i F_i^T
            Gt = solve_lower(Sp, solve_lower(Sp, np.ascontiguousarray(C.T)), trans=True)   # G^T = P^-^-1 C^T
            G = Gt.T
            dx = deviations(xs_s[k + 1][None, :], xf, self.residual_x)[0]
            xs_s[k] = self._state_add1(xs[k], G @ dx)
            B = D - Fd @ Gt                                      # rows D_i - G F_i
            pre = np.empty((rows + 2 * n, n))
            pre[rows:rows + n] = sqrtQ.T @ Gt                    # (G sqrt(Q))^T
            pre[rows + n:] = S_s[k + 1].T @ Gt                   # (G Ss_{k+1})^T
            if self._fold_w0:
                np.multiply(B, self._qr_scale, out=pre[:rows])
                Ss = qr_upper(pre).T
            else:
                np.multiply(B[1:], self._qr_scale, out=pre[:rows])
                Ss = qr_upper(pre).T
                Ss, rec2 = cholupdate_or_refactor(np.ascontiguousarray(Ss), B[0], self._Wc0)
                rec += int(rec2)
            self._check_result("rts_smoother", xs_s[k], Ss)
            self.n_recoveries += rec
            S_s[k] = tril_sign_normalized(Ss)
            Ks[k] = G
        return xs_s, S_s, Ks
