r"""Extended Kalman filter (additive noise).

Time update::

    x^- = f(x, u),            F = df/dx (x, u)
    P^- = F P F^T + Q

Measurement update (Joseph form, which keeps P symmetric positive
semidefinite under rounding and for any gain)::

    H   = dh/dx (x^-),        Pyy = H P^- H^T + R
    K   = P^- H^T Pyy^{-1}                               (Cholesky solve)
    x   = x^- + K (y - h(x^-))
    P   = (I - K H) P^- (I - K H)^T + K R K^T

Jacobians: pass ``F_jac(x, u) -> (n, n)`` and ``H_jac(x) -> (m, n)`` (for
the biped, :meth:`t2biped.dynamics.process.BipedProcess.state_jacobian`, which
differentiates the integrator analytically through Pinocchio's ABA
derivatives, and :meth:`t2biped.dynamics.process.MeasurementModel.jacobian`). If
omitted, they are central finite differences, evaluated together with
the nominal point in a single batched call of the model on 2n + 1
states; step :math:`h_j = \epsilon^{1/3} \max(1, |x_j|)`
(:math:`\epsilon^{1/3} \approx 6 \times 10^{-6}`, the step that balances
truncation O(h^2) against rounding O(eps/h)), overridable with ``fd_step``.
"""

from __future__ import annotations

from typing import Any, Callable, Literal

import numpy as np

from ..errors import ParameterError, ShapeError
from ._linalg import chol_lower, solve_lower
from .base import NumericalError, Estimator, MeasurementFunction, ProcessModel
from .cholupdate import nearest_pd_cholesky

__all__ = ["EKF", "FD_REL_STEP"]

#: Default relative central-difference step, eps^(1/3).
FD_REL_STEP: float = float(np.finfo(float).eps ** (1.0 / 3.0))


class EKF(Estimator):
    """Extended Kalman filter; see the module docstring for the equations.

    Parameters
    ----------
    f, h, Q, R, x0, P0, S0, nonfinite_measurement
        As for :class:`~t2biped.estimation.ukf.UKF`.
    F_jac : callable ``F_jac(x, u) -> (n, n)``, optional
        Jacobian of ``f`` with respect to the state at a single state ``x`` (n,).
    H_jac : callable ``H_jac(x) -> (m, n)``, optional
        Jacobian of ``h`` at ``x`` (n,).
    fd_step : float, optional
        Relative finite-difference step (default ``FD_REL_STEP``).
    dt, vectorize, residual_z, state_add
        filterpy's conventions, as for :class:`~t2biped.estimation.ukf.UKF`
        (with ``dt``, ``F_jac`` is called ``F_jac(x, dt, **fx_args)``).
    """

    name = "EKF"

    def __init__(self, f: ProcessModel, h: MeasurementFunction, Q: Any, R: Any, x0: Any,
                 P0: Any = None, F_jac: Callable[[np.ndarray, Any], np.ndarray] | None = None,
                 H_jac: Callable[[np.ndarray], np.ndarray] | None = None, *, S0: Any = None,
                 fd_step: float | None = None,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise",
                 dt: float | None = None, vectorize: bool = True,
                 residual_z: Callable | None = None, state_add: Callable | None = None) -> None:
        for name, jac in (("F_jac", F_jac), ("H_jac", H_jac)):
            if jac is not None and not callable(jac):
                raise ParameterError(f"EKF: {name} must be callable or None")
        step = FD_REL_STEP if fd_step is None else float(fd_step)
        if not (np.isfinite(step) and 0.0 < step < 1.0):
            raise ParameterError(f"EKF: fd_step must be in (0, 1), got {fd_step}")
        self.F_jac = F_jac
        self.H_jac = H_jac
        self.fd_step = step
        super().__init__(f, h, Q, R, x0, P0, S0=S0, nonfinite_measurement=nonfinite_measurement,
                         dt=dt, vectorize=vectorize, residual_z=residual_z, state_add=state_add)
        self._I = np.eye(self._n)

    def _init_state(self, x0: np.ndarray, P0: np.ndarray, S0: np.ndarray) -> None:
        x0.flags.writeable = False
        P0.flags.writeable = False
        self._x = self._x_prior = self._x_post = x0
        self._cov = self._cov_prior = self._cov_post = P0

    def _fd_points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows [x, x + h_j e_j, x - h_j e_j] and the (exactly representable) steps h."""
        n = x.shape[0]
        h = self.fd_step * np.maximum(1.0, np.abs(x))
        h = (x + h) - x  # representable step
        X = np.empty((2 * n + 1, n))
        X[:] = x
        idx = np.arange(n)
        X[1 + idx, idx] += h
        X[1 + n + idx, idx] -= h
        return X, h

    def _value_and_jac(self, x: np.ndarray, evaluate: Callable[[np.ndarray], np.ndarray],
                       jac: Callable[[np.ndarray], np.ndarray] | None, rows: int,
                       what: str) -> tuple[np.ndarray, np.ndarray]:
        n = x.shape[0]
        if jac is None:
            X, h = self._fd_points(x)
            Y = evaluate(X)
            J = ((Y[1:n + 1] - Y[n + 1:]) / (2.0 * h[:, None])).T
            return Y[0].copy(), np.ascontiguousarray(J)  # a copy: f may reuse its buffer
        value = evaluate(x[None, :])[0].copy()
        J = np.asarray(jac(x), dtype=float)
        if J.shape != (rows, n):
            raise ShapeError(f"EKF: {what} returned shape {J.shape}, expected ({rows}, {n})")
        if not np.isfinite(J).all():
            raise NumericalError(f"EKF: {what} returned NaN or inf; filter state left unchanged")
        return value, J

    def predict(self, u: Any = None, dt: float | None = None, fx: Callable | None = None,
                **fx_args: Any) -> None:
        """Time update; sets ``x_prior``, ``P_prior`` (and ``x``, ``P``).

        ``fx``, ``dt``, ``fx_args`` as for :meth:`UKF.predict <t2biped.estimation.ukf.UKF.predict>`
        (a given ``F_jac`` is called with the same arguments as ``f``).
        """
        caller = None if (dt is None and fx is None and not fx_args and self.dt is None) \
            else self._f_caller(u, dt, fx, fx_args)
        if self.F_jac is None:
            jac = None
        elif self.dt is None:
            jac = (lambda x: self.F_jac(x, u, **fx_args))
        else:
            step = self.dt if dt is None else float(dt)
            jac = (lambda x: self.F_jac(x, step, **fx_args))
        x, F = self._value_and_jac(self._x, lambda X: self._eval_f(X, u, caller=caller), jac, self._n,
                                   "F_jac(x, u)")
        P = F @ self._cov @ F.T + self._Q
        P = 0.5 * (P + P.T)
        self._check_finite("EKF.predict", x, P)
        self._commit_prior(np.ascontiguousarray(x), P)

    def update(self, z: Any, R: Any = None, hx_args: Any = (), *, hx: Callable | None = None,
               **hx_kwargs: Any) -> None:
        """Measurement update with ``z`` (m,) (a scalar if m = 1); ``None`` (or NaN under "skip") skips it.

        ``R``, ``hx``, ``hx_args``, ``hx_kwargs`` as for :meth:`UKF.update
        <t2biped.estimation.ukf.UKF.update>` (a given ``H_jac`` is called
        ``H_jac(x, *hx_args, **hx_kwargs)``).
        """
        y = self._measurement(z)
        if y is None:
            self._skip_update()
            return
        caller = None if (hx is None and not hx_kwargs and type(hx_args) is tuple and not hx_args) \
            else self._h_caller(hx, hx_args, hx_kwargs)
        R_k, sqrtR = (self._R, self._sqrtR) if R is None else self._update_R(R)
        x, P = self._x, self._cov
        H_jac = self.H_jac
        if H_jac is not None and caller is not None:
            args = hx_args if isinstance(hx_args, tuple) else (hx_args,)
            H_jac = (lambda x_: self.H_jac(x_, *args, **hx_kwargs))
        y_hat, H = self._value_and_jac(x, lambda X: self._eval_h(X, caller=caller), H_jac, self._m, "H_jac(x)")
        PHt = P @ H.T
        Pyy = H @ PHt + R_k
        Ly, info = chol_lower(Pyy)
        rec = 0
        if info != 0 or not np.diagonal(Ly).min() > 0.0:
            Ly, rec = nearest_pd_cholesky(Pyy), 1
        Kt = solve_lower(Ly, solve_lower(Ly, np.ascontiguousarray(PHt.T)), trans=True)
        K = Kt.T
        r = self._residual_z1(y, y_hat)
        x_new = x + K @ r if self.state_add is None else self._state_add1(x, K @ r)
        A = self._I - K @ H
        KSr = K @ sqrtR
        P_new = A @ P @ A.T + KSr @ KSr.T
        P_new = 0.5 * (P_new + P_new.T)
        self._check_finite("EKF.update", x_new, P_new)
        self.n_recoveries += rec
        self._set_innovation(r, Ly)
        self._commit_post(x_new, P_new)
