r"""Unscented Kalman filter (additive noise), full-covariance form.

Julier and Uhlmann (1997), scaled sigma points of van der Merwe and Wan
(2001); the reference against which :class:`~t2biped.estimation.srukf.SRUKF`
is tested (they agree to rounding: ~1e-14 relative at alpha = 1, ~1e-10 at
alpha = 1e-3, where the unscented mean itself carries that much rounding).

Time update, with :math:`S = \mathrm{chol}(P_{k-1})`::

    X        = [x, x + gamma S, x - gamma S]                     (2n+1 sigma points)
    X*       = f(X, u)                                           (one batched call)
    x^-      = sum_i Wm_i X*_i
    P^-      = sum_i Wc_i (X*_i - x^-)(X*_i - x^-)^T + Q

Measurement update. The sigma points are *redrawn* from (x^-, P^-), so
that the additive process noise Q reaches Pyy and Pxy (this makes the
filter exact on linear-Gaussian models; filterpy does the same)::

    X        = [x^-, x^- + gamma S^-, x^- - gamma S^-],  S^- = chol(P^-)
    Y        = h(X),  y^- = sum_i Wm_i Y_i
    Pyy      = sum_i Wc_i (Y_i - y^-)(Y_i - y^-)^T + R
    Pxy      = sum_i Wc_i (X_i - x^-)(Y_i - y^-)^T
    K        = Pxy Pyy^{-1}                                      (Cholesky solve)
    x        = x^- + K (y - y^-),   P = P^- - K Pyy K^T

A Cholesky factorization of a covariance that has lost positive
definiteness (rounding; or beta < alpha^2, which can make the unscented
covariance genuinely indefinite, see :mod:`.srukf`) is redone on its
projection onto the positive-definite cone and counted in
``n_recoveries``. The sigma points of both updates are built as
x + E S^T with the constant E = gamma [0; I; -I] (:func:`.sigma_offsets`),
and Pxy = S (E^T diag(Wc) (Y - y^-)), since X_i - x = (E S^T)_i exactly.
"""

from __future__ import annotations

from typing import Any, Callable, Literal

import numpy as np

from ._linalg import chol_lower, solve_lower
from ..errors import ParameterError
from .base import (Estimator, MeanFunction, MeasurementFunction, ProcessModel, Residual, as_covariance,
                   psd_sqrt)
from .cholupdate import nearest_pd_cholesky
from .sigma_points import deviations, merwe_weights, sigma_offsets, ut_mean

__all__ = ["UKF"]


class UKF(Estimator):
    """Unscented Kalman filter; see the module docstring for the equations.

    Parameters
    ----------
    f, h : callables
        Batched process model ``f(X, u)`` (N, n) -> (N, n) and measurement
        model ``h(X)`` (N, n) -> (N, m); with ``dt`` given, ``f(X, dt)``
        (filterpy's ``fx``); with ``vectorize=False``, per-state ``f(x, ...)``
        and ``h(x)`` (wrapped, one call per sigma point).
    Q, R : (n, n), (m, m) arrays
        Process and measurement noise covariances: Q symmetric positive semi-definite
        (singular allowed, e.g. ``filterpy.common.Q_discrete_white_noise``), R positive definite.
        A scalar means ``s I`` (a scalar R: a 1-D measurement).
    x0 : (n,) array
        Initial mean.
    P0 : (n, n) array, optional
        Initial covariance (positive semi-definite). Give either ``P0`` or ``S0`` (``P0 = S0 S0^T``).
    alpha, beta, kappa : float
        Scaled-UT parameters (paper: 1, 2, 0; see :mod:`.sigma_points`).
    nonfinite_measurement : {"raise", "skip"}
        What :meth:`update` does with a NaN/inf measurement.
    dt : float, optional
        Time step: ``f`` is then called ``f(X, dt, **fx_args)`` as filterpy's ``fx``.
    vectorize : bool
        ``False`` wraps per-state ``f``, ``h``, ``residual_x``, ``residual_z``
        and ``state_add`` (filterpy's functions, unchanged) into batched ones.
    residual_x, residual_z : callables ``residual(A, b)``, optional
        Batched residuals of rows ``A`` (N, d) from ``b`` (d,), default ``A - b``
        (e.g. wrap an angle difference to [-pi, pi)). ``residual_x`` is used on
        the propagated sigma points (predict, smoother); the redrawn ones are
        x + E S^T, whose deviations E S^T are used as they are.
    x_mean_fn, z_mean_fn : callables ``mean_fn(Y, Wm)``, optional
        Weighted means of the rows of Y (e.g. a circular mean), default
        :func:`.unscented_mean`.
    state_add : callable ``state_add(X, dX)``, optional
        Batched x + dx used for x = x^- + K y (default ``+``).
    """

    name = "UKF"

    def __init__(self, f: ProcessModel, h: MeasurementFunction, Q: Any, R: Any, x0: Any,
                 P0: Any = None, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0, *,
                 S0: Any = None, nonfinite_measurement: Literal["raise", "skip"] = "raise",
                 dt: float | None = None, vectorize: bool = True,
                 residual_x: Residual | None = None, residual_z: Residual | None = None,
                 x_mean_fn: MeanFunction | None = None, z_mean_fn: MeanFunction | None = None,
                 state_add: Callable | None = None) -> None:
        super().__init__(f, h, Q, R, x0, P0, S0=S0, nonfinite_measurement=nonfinite_measurement,
                         dt=dt, vectorize=vectorize, residual_z=residual_z, state_add=state_add)
        self._init_unscented_hooks(residual_x, x_mean_fn, z_mean_fn)
        self.weights = merwe_weights(self._n, alpha, beta, kappa)
        self._Wc_col = np.ascontiguousarray(self.weights.Wc[:, None])
        self._E = sigma_offsets(self._n, self.weights.gamma)
        self.K: np.ndarray | None = None
        """Kalman gain (n, m) of the last update (``None`` before any)."""

    def _init_state(self, x0: np.ndarray, P0: np.ndarray, S0: np.ndarray) -> None:
        x0.flags.writeable = False
        P0.flags.writeable = False
        self._x = self._x_prior = self._x_post = x0
        self._cov = self._cov_prior = self._cov_post = P0

    def _sqrt(self, P: np.ndarray) -> tuple[np.ndarray, int]:
        """(lower root of P, 1 if it needed the PD projection else 0).

        The Cholesky factor; for a P that is singular but positive
        semi-definite to rounding (a P0 or Q with exactly known directions)
        the jitter-free :func:`.psd_sqrt` (not a recovery); only a P
        indefinite beyond rounding is projected (counted in ``n_recoveries``).
        """
        L, info = chol_lower(P)
        if info == 0 and L.diagonal().min() > 0.0:
            return L, 0
        try:
            return psd_sqrt(P, "P"), 0
        except ParameterError:
            return nearest_pd_cholesky(P), 1

    def _propagate(self, x: np.ndarray, P: np.ndarray, u: Any = None,
                   caller: Callable[[np.ndarray], np.ndarray] | None = None,
                   Q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Unscented transform of (x, P) through f: (x^-, P^-, sigma deviations E S^T, f deviations, rec)."""
        S, rec = self._sqrt(P)
        Dx = self._E @ S.T                                   # X - x = gamma [0, S, -S]^T, exactly
        X = Dx + x                                           # sigma points (2n+1, n)
        Xf = self._eval_f(X, u, check_finite=False, caller=caller)   # one batched model call
        xf = ut_mean(Xf, self.weights.Wm, self.x_mean_fn)
        D = deviations(Xf, xf, self.residual_x)
        Pf = D.T @ (self._Wc_col * D) + (self._Q if Q is None else Q)
        Pf = 0.5 * (Pf + Pf.T)
        self._check_result("predict", xf, Pf, Xf, "f(X, u)")
        return xf, Pf, Dx, D, rec

    def predict(self, u: Any = None, dt: float | None = None, fx: Callable | None = None,
                **fx_args: Any) -> None:
        """Time update (module doc); sets ``x_prior``, ``P_prior`` (and ``x``, ``P``).

        ``fx`` replaces ``f`` for this call; ``dt`` (filters built with ``dt``)
        this step's time step; ``fx_args`` go to the model as keywords.
        """
        caller = None if (dt is None and fx is None and not fx_args and self.dt is None) \
            else self._f_caller(u, dt, fx, fx_args)
        x, P, _, _, rec = self._propagate(self._x, self._cov, u, caller)
        self.n_recoveries += rec
        self._commit_prior(x, P)

    def update(self, z: Any, R: Any = None, hx_args: Any = (), *, hx: Callable | None = None,
               **hx_kwargs: Any) -> None:
        """Measurement update with ``z`` (m,) (a scalar if m = 1); ``None`` (or NaN under "skip") skips it.

        ``R`` overrides the measurement noise for this update (a scalar: ``s I``);
        ``hx`` replaces ``h``, called ``h(X, *hx_args, **hx_kwargs)``.
        """
        y = self._measurement(z)
        if y is None:
            self._skip_update()
            return
        caller = None if (hx is None and not hx_kwargs and type(hx_args) is tuple and not hx_args) \
            else self._h_caller(hx, hx_args, hx_kwargs)
        R_k = self._R if R is None else self._update_R(R)[0]
        x, P = self._x, self._cov
        S, rec = self._sqrt(P)
        X = self._E @ S.T                                    # sigma points, redrawn from (x^-, P^-)
        X += x
        Y = self._eval_h(X, check_finite=False, caller=caller)
        y_hat = ut_mean(Y, self.weights.Wm, self.z_mean_fn)
        Dy = deviations(Y, y_hat, self.residual_z)
        WDy = self._Wc_col * Dy
        Pyy = Dy.T @ WDy + R_k
        Pxy = S @ (self._E.T @ WDy)                          # X_i - x = (E S^T)_i exactly
        Ly, info = chol_lower(Pyy)
        rec_y = 0
        if info != 0 or not np.diagonal(Ly).min() > 0.0:
            self._diagnose("update", Y, "h(X)")
            Ly, rec_y = nearest_pd_cholesky(Pyy), 1
        # K = Pxy Pyy^-1:  K^T = Ly^-T (Ly^-1 Pxy^T)
        Ut = solve_lower(Ly, Pxy.T)
        K = solve_lower(Ly, Ut, trans=True).T
        r = self._residual_z1(y, y_hat)                      # y = z - z^ (filterpy's residual)
        x_new = x + K @ r if self.state_add is None else self._state_add1(x, K @ r)
        P_new = P - Ut.T @ Ut                                # P - K Pyy K^T
        P_new = 0.5 * (P_new + P_new.T)
        self._check_result("update", x_new, P_new, Y, "h(X)")
        self.n_recoveries += rec + rec_y
        self.K = K
        self._set_innovation(r, Ly)
        self._commit_post(x_new, P_new)

    def rts_smoother(self, xs: Any, Ps: Any, Qs: Any = None, dts: Any = None,
                     us: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Unscented Rauch-Tung-Striebel smoother (Sarkka 2008, eq. 14-16, additive noise).

        From the filtered ``xs`` (N, n), ``Ps`` (N, n, n) (e.g. of
        :meth:`batch_filter`), backwards for k = N-2 .. 0: sigma points of
        (x_k, P_k), :math:`\mathcal X_i = x_k + (E S_k^T)_i`, through f::

            x^-   = sum_i Wm_i f(X_i),   P^- = sum_i Wc_i (f(X_i) - x^-)(.)^T + Q_{k+1}
            C     = sum_i Wc_i (X_i - x_k)(f(X_i) - x^-)^T
            G     = C (P^-)^-1                                   (Cholesky solve)
            xs_k  = x_k + G (xs_{k+1} - x^-),   Ps_k = P_k + G (Ps_{k+1} - P^-) G^T

        Step k -> k+1 uses ``Qs[k+1]``, ``dts[k+1]``, ``us[k+1]`` (each
        default: the filter's Q, dt, None), the same indexing as
        :meth:`batch_filter` and filterpy's linear ``rts_smoother``. (filterpy's
        UKF smoother uses ``dts[k]`` and ignores ``Qs``: equal for a constant
        dt and Q.) Hooks ``residual_x``, ``x_mean_fn`` and ``state_add`` apply.
        Returns ``(xs, Ps, Ks)`` as filterpy (Ks: the gains G, zero at N-1).
        """
        xs, Ps, Qs, dts, us = self._smoother_inputs(xs, Ps, Qs, dts, us)
        N, n = xs.shape
        xs_s, Ps_s, Ks = xs.copy(), Ps.copy(), np.zeros((N, n, n))
        for k in range(N - 2, -1, -1):
            Qk = None if Qs[k + 1] is None else as_covariance(Qs[k + 1], n, "Qs[k]")[0]
            caller = self._f_caller(us[k + 1], dts[k + 1])
            xf, Pf, Dx, Df, _ = self._propagate(xs[k], Ps[k], us[k + 1], caller, Qk)
            C = Dx.T @ (self._Wc_col * Df)                   # cross covariance of x_k and x_{k+1}
            Lf, info = chol_lower(Pf)
            if info != 0 or not np.diagonal(Lf).min() > 0.0:
                Lf = nearest_pd_cholesky(Pf)
            G = solve_lower(Lf, solve_lower(Lf, np.ascontiguousarray(C.T)), trans=True).T   # C Pf^-1
            dx = deviations(xs_s[k + 1][None, :], xf, self.residual_x)[0]
            xs_s[k] = self._state_add1(xs[k], G @ dx)
            Pk = Ps[k] + G @ (Ps_s[k + 1] - Pf) @ G.T
            Ps_s[k] = 0.5 * (Pk + Pk.T)
            Ks[k] = G
        return xs_s, Ps_s, Ks
