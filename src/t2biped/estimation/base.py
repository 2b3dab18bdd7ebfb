r"""The common interface of the state estimators, and their input checks.

Every filter estimates the state of the discrete model with additive noise

.. math::
    x_{k+1} = f(x_k, u_k) + w_k, \quad w_k \sim N(0, Q), \qquad
    y_k = h(x_k) + v_k, \quad v_k \sim N(0, R),

with batched models: ``f(X, u)`` maps states ``X`` of shape (N, n) to
(N, n) and ``h(X)`` maps (N, n) to (N, m), one call per batch of sigma
points or particles. ``u`` is passed through untouched (``None`` if the
model takes no input).

Life cycle and read-outs (the same for all filters)::

    flt = SRUKF(f, h, Q, R, x0, P0)          # or S0=... (P0 = S0 S0^T)
    flt.predict(u)   # x_prior, P_prior <- a priori estimate of x(k+1 | k)
    flt.update(y)    # x_post,  P_post  <- a posteriori estimate of x(k+1 | k+1)
    flt.x, flt.P     # the latest of the two (like filterpy)

filterpy's surface (``docs/from-filterpy.md``). ``x`` and ``P`` are
settable (validated; the SRUKF re-factors its root); ``Q`` and ``R`` are
read-only arrays with validating setters (a scalar means ``s I``).
``predict(u=None, dt=None, fx=None, **fx_args)`` and
``update(z, R=None, hx_args=(), hx=None, **hx_kwargs)``; with ``dt`` given
at construction, ``f`` is called ``f(X, dt, **fx_args)`` like filterpy's
``fx``, and ``vectorize=False`` wraps per-state ``f(x, ...)``, ``h(x)``
and hooks. After an update: ``y`` (residual), ``S`` (innovation covariance
Pyy), ``SI``, ``log_likelihood``, ``likelihood``, ``mahalanobis``
(computed on first access from the Cholesky factor of ``S``). Hooks by
filterpy's names, batched over rows: ``residual_x(X, x)``,
``residual_z(Y, y)``, ``x_mean_fn(X, Wm)``, ``z_mean_fn(Y, Wm)``,
``state_add(X, dX)``.

``predict`` and ``update`` each compute everything into locals and
commit only at the end: if any step raises (bad input, a model returning
NaN, a covariance that cannot be factored), the filter is left exactly as
it was. Committed arrays are read-only; the read-outs never alias a
buffer that a later step will overwrite.

Measurements. ``update(None)`` means "no measurement this sample": the
posterior is the prior and ``n_skipped_updates`` counts it. A measurement
containing NaN or inf raises ``ValueError`` by default
(``nonfinite_measurement="raise"``); with ``nonfinite_measurement="skip"``
it is treated like ``None`` (the whole update is skipped and counted,
no partial update with the finite components).

Bad construction input (wrong shapes, non-symmetric or indefinite ``Q`` or ``P0``
(an eigenvalue below minus the rounding tolerance of :func:`psd_tolerance`; a singular
PSD one is accepted), a non-positive-definite ``R``, NaN anywhere) raises
:class:`~t2biped.errors.ShapeError` or :class:`~t2biped.errors.ParameterError`,
both ``ValueError``.
"""

from __future__ import annotations

import abc
import math
from typing import Any, Callable, Literal

import numpy as np

from ..errors import ParameterError, ShapeError, T2BipedError
from ._inputs import (_PSD_RTOL, _SYM_RTOL, MeanFunction, Residual, _read_only, as_covariance,  # noqa: F401
                      as_sqrt, as_state, per_state, per_state_pair, psd_sqrt, psd_tolerance)
from ._linalg import _add_reduce, all_finite
from ._readouts import FilterpyReadouts

__all__ = ["Estimator", "NumericalError", "ProcessModel", "MeasurementFunction", "as_state",
           "as_covariance", "as_sqrt"]

#: ``f(X, u) -> X'``: batched process model, (N, n) -> (N, n).
ProcessModel = Callable[[np.ndarray, Any], np.ndarray]
#: ``h(X) -> Y``: batched measurement model, (N, n) -> (N, m).
MeasurementFunction = Callable[[np.ndarray], np.ndarray]



class NumericalError(T2BipedError, ValueError):
    """A filter step produced NaN or inf from finite input (the step is not committed)."""


class Estimator(FilterpyReadouts, abc.ABC):
    """Base class: construction checks, read-outs, counters, model-call checks.

    Subclasses implement :meth:`predict` and :meth:`update` and store the
    covariance in their own representation (``P``, or the SRUKF's root ``sqrtP``);
    :meth:`_to_P` converts it for the read-outs.

    Attributes
    ----------
    n_predicts, n_updates : int
        Completed steps.
    n_skipped_updates : int
        Updates skipped because the measurement was ``None`` (or non-finite
        under ``nonfinite_measurement="skip"``).
    n_recoveries : int
        Numerical recoveries: a Cholesky factorization or downdate that
        failed and was redone from the full (projected) covariance. Zero
        in normal operation; see :mod:`t2biped.estimation.cholupdate`.
    """

    #: Short name used in error messages.
    name: str = "Estimator"

    def __init__(self, f: ProcessModel, h: MeasurementFunction, Q: Any, R: Any, x0: Any,
                 P0: Any = None, *, S0: Any = None,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise",
                 dt: float | None = None, vectorize: bool = True,
                 residual_z: Residual | None = None, state_add: Callable | None = None) -> None:
        if not callable(f):
            raise ParameterError(f"{self.name}: f must be callable f(X, u) -> (N, n), got {type(f).__name__}")
        if not callable(h):
            raise ParameterError(f"{self.name}: h must be callable h(X) -> (N, m), got {type(h).__name__}")
        if nonfinite_measurement not in ("raise", "skip"):
            raise ParameterError(
                f"nonfinite_measurement must be 'raise' or 'skip', got {nonfinite_measurement!r}")
        for hook_name, hook in (("residual_z", residual_z), ("state_add", state_add)):
            if hook is not None and not callable(hook):
                raise ParameterError(f"{self.name}: {hook_name} must be callable or None")
        if dt is not None and not (isinstance(dt, (int, float, np.floating, np.integer))
                                   and math.isfinite(dt) and dt > 0):
            raise ParameterError(f"{self.name}: dt must be a finite number > 0 or None, got {dt!r}")
        self.vectorize = bool(vectorize)
        wrap = (lambda fn: fn) if self.vectorize else (lambda fn: None if fn is None else per_state(fn))
        self.f = wrap(f)
        self.h = wrap(h)
        self.dt = None if dt is None else float(dt)
        self.residual_z = wrap(residual_z)
        self.state_add = state_add if self.vectorize or state_add is None else per_state_pair(state_add)
        self.nonfinite_measurement = nonfinite_measurement
        self._wrap = wrap
        self._innovation: tuple[np.ndarray, np.ndarray] | None = None
        self._innov_cache: dict[str, Any] = {}
        x0 = as_state(x0, "x0")
        self._n = n = x0.shape[0]
        self._set_Q(Q)
        self._set_R(R, None)
        self._m = self._R.shape[0]
        if (P0 is None) == (S0 is None):
            raise ParameterError(f"{self.name}: give exactly one of P0 (covariance) and S0 (its square root)")
        if P0 is not None:
            P0, S0 = as_covariance(P0, n, "P0")
        else:
            S0 = as_sqrt(S0, n, "S0")
            P0 = S0 @ S0.T
        self.n_predicts = 0
        self.n_updates = 0
        self.n_skipped_updates = 0
        self.n_recoveries = 0
        self._init_state(x0, P0, S0)

    # --- to be provided by subclasses ------------------------------------
    @abc.abstractmethod
    def _init_state(self, x0: np.ndarray, P0: np.ndarray, S0: np.ndarray) -> None:
        """Set the current, prior and posterior state from the validated x0, P0, S0."""

    @abc.abstractmethod
    def predict(self, u: Any = None) -> None:
        """Time update: a priori estimate of the next state given input ``u``."""

    @abc.abstractmethod
    def update(self, y: Any) -> None:
        """Measurement update with measurement ``y`` of shape (m,) (or ``None``)."""

    def _to_P(self, cov: np.ndarray) -> np.ndarray:
        """Covariance from the stored representation (identity unless overridden)."""
        return cov

    # --- commit ------------------------------------------------------------
    def _commit_prior(self, x: np.ndarray, cov: np.ndarray) -> None:
        x.flags.writeable = False
        cov.flags.writeable = False
        self._x = self._x_prior = x
        self._cov = self._cov_prior = cov
        self.n_predicts += 1

    def _commit_post(self, x: np.ndarray, cov: np.ndarray) -> None:
        x.flags.writeable = False
        cov.flags.writeable = False
        self._x = self._x_post = x
        self._cov = self._cov_post = cov
        self.n_updates += 1

    def _skip_update(self) -> None:
        """No measurement: the posterior is the current estimate."""
        self._x_post = self._x
        self._cov_post = self._cov
        self.n_skipped_updates += 1

    # --- whole sequences -------------------------------------------------------
    def relabel(self, g: Callable[[np.ndarray], np.ndarray], jacobian: Any) -> None:
        r"""Carry the current estimate across a known map :math:`x \mapsto g(x)`.

        Used at a support exchange (:mod:`t2biped.dynamics.exchange`): the impact and
        the relabelling of the legs act on the state between two samples.
        Mean :math:`\hat x \leftarrow g(\hat x)`; covariance
        :math:`P \leftarrow J P J^T`, :math:`J = \partial g/\partial x` at
        :math:`\hat x` (``jacobian``, n x n): the first-order propagation of
        a Gaussian through a deterministic map, no noise added. Prior,
        posterior and current read-outs all become the mapped estimate, so
        the filter goes on exactly as one started fresh at
        (:math:`g(\hat x)`, :math:`J P J^T`). The SRUKF keeps a triangular
        root (QR of :math:`(J S)^T`); the particle filter maps each particle.
        """
        J = np.asarray(jacobian, dtype=float)
        if J.shape != (self._n, self._n):
            raise ShapeError(f"{self.name}.relabel: jacobian must be ({self._n}, {self._n}), got {J.shape}")
        x = np.asarray(g(np.array(self._x)), dtype=float)
        if x.shape != (self._n,):
            raise ShapeError(f"{self.name}.relabel: g(x) must have shape ({self._n},), got {x.shape}")
        cov = self._relabel_cov(J)
        self._check_finite(f"{self.name}.relabel", x, cov)
        x.flags.writeable = False
        cov.flags.writeable = False
        self._x = self._x_prior = self._x_post = x
        self._cov = self._cov_prior = self._cov_post = cov

    def _relabel_cov(self, J: np.ndarray) -> np.ndarray:
        """The stored covariance representation mapped by J (P -> J P J^T)."""
        P = J @ self._cov @ J.T
        return 0.5 * (P + P.T)

    # --- read-outs ---------------------------------------------------------
    @property
    def dim_x(self) -> int:
        """State dimension n."""
        return self._n

    @property
    def dim_z(self) -> int:
        """Measurement dimension m."""
        return self._m

    @property
    def x(self) -> np.ndarray:
        """Latest state estimate (a posteriori after update, a priori after predict), read-only.

        Settable: ``flt.x = v`` validates ``v`` (shape (n,), finite) and makes
        it the estimate the next :meth:`predict` or :meth:`update` starts
        from (``x_prior`` and ``x_post`` keep the values of the last steps).
        """
        return self._x

    @x.setter
    def x(self, value: Any) -> None:
        self._set_x(_read_only(as_state(value, "x", self._n)))

    @property
    def P(self) -> np.ndarray:
        """Covariance of :attr:`x`, read-only.

        Settable: ``flt.P = M`` validates ``M`` (symmetric positive
        semi-definite; a scalar means ``s I``); the SRUKF recomputes its root.
        In-place arithmetic (``flt.P *= 100``) raises ``ValueError``
        (read-only); write ``flt.P = flt.P * 100``.
        """
        P = self._to_P(self._cov)
        return P if P is self._cov else _read_only(P)

    @P.setter
    def P(self, value: Any) -> None:
        P, L = as_covariance(value, self._n, "P")
        self._set_cov(P, L)

    def _set_x(self, x: np.ndarray) -> None:
        self._x = x

    def _set_cov(self, P: np.ndarray, L: np.ndarray) -> None:
        """Store a validated covariance (P, a lower root L) in this filter's representation."""
        self._cov = _read_only(P)

    def _init_unscented_hooks(self, residual_x: Residual | None, x_mean_fn: MeanFunction | None,
                              z_mean_fn: MeanFunction | None) -> None:
        """Store the unscented filters' hooks (``residual_x`` wrapped per state if not vectorized)."""
        for hook_name, hook in (("residual_x", residual_x), ("x_mean_fn", x_mean_fn), ("z_mean_fn", z_mean_fn)):
            if hook is not None and not callable(hook):
                raise ParameterError(f"{self.name}: {hook_name} must be callable or None")
        self.residual_x = self._wrap(residual_x)
        self.x_mean_fn = x_mean_fn
        self.z_mean_fn = z_mean_fn

    # --- filterpy's innovation read-outs ------------------------------------
    @property
    def x_prior(self) -> np.ndarray:
        """A priori mean x(k+1 | k) from the last :meth:`predict` (x0 before any)."""
        return self._x_prior

    @property
    def P_prior(self) -> np.ndarray:
        """A priori covariance from the last :meth:`predict` (P0 before any)."""
        return self._to_P(self._cov_prior)

    @property
    def x_post(self) -> np.ndarray:
        """A posteriori mean from the last :meth:`update` (x0 before any)."""
        return self._x_post

    @property
    def P_post(self) -> np.ndarray:
        """A posteriori covariance from the last :meth:`update` (P0 before any)."""
        return self._to_P(self._cov_post)

    @property
    def Q(self) -> np.ndarray:
        """Process noise covariance (n, n), read-only; assign to change it.

        ``flt.Q = M`` validates M (symmetric positive semi-definite; a scalar
        means ``s I``) and refreshes its square root (the SRUKF's QR input).
        An item edit ``flt.Q[0, 0] = 0`` raises ``ValueError`` (read-only)
        instead of being silently ignored by the cached root: write
        ``Q = flt.Q.copy(); Q[0, 0] = 0; flt.Q = Q``.
        """
        return self._Q

    @Q.setter
    def Q(self, value: Any) -> None:
        self._set_Q(value)
        self._noise_changed()

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance (m, m), read-only; assign to change it.

        ``flt.R = M`` validates M (same m, symmetric positive definite; a
        scalar ``s`` means ``s I``) and refreshes its root, as for :attr:`Q`.
        """
        return self._R

    @R.setter
    def R(self, value: Any) -> None:
        self._set_R(value, self._m)
        self._noise_changed()

    def _set_Q(self, value: Any) -> None:
        Q, sqrtQ = as_covariance(value, self._n, "Q")
        self._Q, self._sqrtQ = _read_only(Q), _read_only(sqrtQ)

    def _set_R(self, value: Any, m: int | None) -> None:
        R, sqrtR = as_covariance(value, m, "R", definite=True)
        self._R, self._sqrtR = _read_only(R), _read_only(sqrtR)

    def _noise_changed(self) -> None:
        """Hook: Q or R (and their roots) were replaced; subclasses refresh caches."""

    # --- model calls and input checks -----------------------------------------
    def _f_caller(self, u: Any = None, dt: float | None = None, fx: Callable | None = None,
                  fx_args: dict[str, Any] | None = None) -> Callable[[np.ndarray], np.ndarray] | None:
        """The process-model call of one predict, ``X -> f(X, ...)``; None for plain ``f(X, u)``.

        Without ``dt`` at construction: ``f(X, u, **fx_args)``. With it
        (filterpy's convention): ``f(X, dt, **fx_args)``, ``dt`` this call's or
        the constructor's; an input ``u`` then goes in ``fx_args``.
        """
        if dt is None and fx is None and not fx_args and self.dt is None:
            return None
        fn = self.f if fx is None else self._wrap(fx)
        if not callable(fn):
            raise ParameterError(f"{self.name}.predict: fx must be callable, got {type(fx).__name__}")
        kw = fx_args or {}
        if self.dt is None:
            if dt is not None:
                raise ParameterError(f"{self.name}.predict: dt given, but f is f(X, u); construct the filter "
                                     "with dt=... to call f(X, dt) as filterpy does")
            return lambda X: fn(X, u, **kw)
        if u is not None:
            raise ParameterError(f"{self.name}.predict: this filter calls f(X, dt, **fx_args) (constructed with "
                                 f"dt): give a time step as predict(dt=...), inputs as keyword arguments "
                                 f"(got a positional u = {u!r:.40})")
        step = self.dt if dt is None else float(dt)
        return lambda X: fn(X, step, **kw)

    def _h_caller(self, hx: Callable | None = None, hx_args: Any = (),
                  hx_kwargs: dict[str, Any] | None = None) -> Callable[[np.ndarray], np.ndarray] | None:
        """The measurement-model call of one update, ``X -> h(X, *hx_args, **hx_kwargs)``; None for h(X)."""
        if hx is None and not hx_kwargs and (hx_args is None or (isinstance(hx_args, tuple) and not hx_args)):
            return None
        fn = self.h if hx is None else self._wrap(hx)
        if not callable(fn):
            raise ParameterError(f"{self.name}.update: hx must be callable, got {type(hx).__name__}")
        args = hx_args if isinstance(hx_args, tuple) else (hx_args,)
        kw = hx_kwargs or {}
        return lambda X: fn(X, *args, **kw)

    def _residual_z1(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        """Innovation z - z^ (m,), through ``residual_z`` (called on a batch of one) if given."""
        if self.residual_z is None:
            return z - z_hat
        r = np.asarray(self.residual_z(z[None, :], z_hat), dtype=float)
        if r.shape != (1, self._m):
            raise ShapeError(f"{self.name}.update: residual_z returned shape {r.shape}, expected (1, {self._m})")
        return r[0]

    def _state_add1(self, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """x + dx (n,), through ``state_add`` (called on a batch of one) if given."""
        if self.state_add is None:
            return x + dx
        out = np.asarray(self.state_add(x[None, :], dx[None, :]), dtype=float)
        if out.shape != (1, self._n):
            raise ShapeError(f"{self.name}.update: state_add returned shape {out.shape}, expected (1, {self._n})")
        return out[0]

    def _update_R(self, R: Any) -> tuple[np.ndarray, np.ndarray]:
        """(R, its lower root) for one update: the filter's, or a validated override (scalar: s I)."""
        if R is None:
            return self._R, self._sqrtR
        return as_covariance(R, self._m, "R", definite=True)

    def _eval_f(self, X: np.ndarray, u: Any, check_finite: bool = True,
                caller: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """f(X, u) (or ``caller(X)``) with its shape checked (and finiteness, unless the caller checks)."""
        Y = np.asarray(self.f(X, u) if caller is None else caller(X), dtype=float)
        if Y.shape != X.shape:
            raise ShapeError(f"{self.name}.predict: f(X, u) returned shape {Y.shape}, expected {X.shape}")
        if check_finite:
            self._diagnose("predict", Y, "f(X, u)")
        return Y

    def _eval_h(self, X: np.ndarray, check_finite: bool = True,
                caller: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """h(X) (or ``caller(X)``) with its shape checked (and finiteness, unless the caller checks)."""
        Y = np.asarray(self.h(X) if caller is None else caller(X), dtype=float)
        if Y.shape != (X.shape[0], self._m):
            raise ShapeError(f"{self.name}.update: h(X) returned shape {Y.shape}, "
                             f"expected ({X.shape[0]}, {self._m})")
        if check_finite:
            self._diagnose("update", Y, "h(X)")
        return Y

    def _diagnose(self, step: str, Y: np.ndarray, what: str) -> None:
        """Raise :class:`NumericalError` naming the model if its output ``Y`` has NaN/inf."""
        if not all_finite(Y):
            bad = int((~np.isfinite(Y)).any(axis=1).sum())
            raise NumericalError(f"{self.name}.{step}: {what} returned NaN or inf for {bad} of "
                             f"{Y.shape[0]} states; filter state left unchanged")

    def _check_result(self, step: str, x: np.ndarray, cov: np.ndarray,
                      model_out: np.ndarray | None = None, what: str = "") -> None:
        """One cheap finiteness check of a step's result before it is committed.

        On failure, blames the model output if that is where NaN/inf came
        from, else the step itself; :class:`NumericalError` either way.
        """
        if math.isfinite(_add_reduce(x) + _add_reduce(cov, axis=None)):
            return
        if model_out is not None:
            self._diagnose(step, model_out, what)
        raise NumericalError(f"{self.name}.{step}: result contains NaN or inf; filter state left unchanged")

    def _measurement(self, y: Any) -> np.ndarray | None:
        """Validated measurement (m,), or None if the update is to be skipped."""
        if y is None:
            return None
        try:
            arr = y if type(y) is np.ndarray and y.dtype == np.float64 else np.asarray(y, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.name}.update: measurement is not numeric: {exc}") from exc
        if arr.shape != (self._m,):
            if arr.size == self._m == 1:           # a scalar z for a 1-D measurement
                arr = arr.reshape(1)
            else:
                raise ShapeError(f"{self.name}.update: measurement must have shape ({self._m},), got {arr.shape}")
        if not all_finite(arr):
            if self.nonfinite_measurement == "skip":
                return None
            raise ValueError(f"{self.name}.update: measurement contains NaN or inf: {arr} "
                             "(pass nonfinite_measurement='skip' to skip such updates)")
        return arr

    def _check_finite(self, step: str, *arrays: np.ndarray) -> None:
        for a in arrays:
            if not all_finite(a):
                raise NumericalError(f"{step}: result contains NaN or inf; filter state left unchanged")

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(n={self._n}, m={self._m}, predicts={self.n_predicts}, "
                f"updates={self.n_updates}, recoveries={self.n_recoveries})")
