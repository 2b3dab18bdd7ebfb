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
from ._linalg import _add_reduce, all_finite, chol_lower, qr_upper

__all__ = ["Estimator", "NumericalError", "ProcessModel", "MeasurementFunction", "as_state",
           "as_covariance", "as_sqrt"]

#: ``f(X, u) -> X'``: batched process model, (N, n) -> (N, n).
ProcessModel = Callable[[np.ndarray, Any], np.ndarray]
#: ``h(X) -> Y``: batched measurement model, (N, n) -> (N, m).
MeasurementFunction = Callable[[np.ndarray], np.ndarray]

_SYM_RTOL = 1e-10


class NumericalError(T2BipedError, ValueError):
    """A filter step produced NaN or inf from finite input (the step is not committed)."""


def as_state(x: Any, name: str = "x0", n: int | None = None) -> np.ndarray:
    """A finite 1-D float vector (copy); ShapeError/ParameterError otherwise."""
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a vector of numbers: {exc}") from exc
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.shape != (n,)):
        want = f"({n},)" if n is not None else "(n,) with n >= 1"
        raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ParameterError(f"{name} contains NaN or inf")
    return arr


#: PSD tolerance factor: an eigenvalue above ``-_PSD_RTOL * n * eps * |M|_2`` is rounding.
_PSD_RTOL = 10.0


def psd_tolerance(lam: np.ndarray) -> float:
    r"""Rounding tolerance of the eigenvalues ``lam`` of a symmetric n x n matrix M.

    A PSD matrix assembled in floating point (e.g. ``G G^T var`` as in
    ``filterpy.common.Q_discrete_white_noise``) carries entry errors of a few
    eps |M|, and a backward-stable eigensolver adds O(n eps |M|_2) (Golub
    and Van Loan, sec. 8.1): an eigenvalue of magnitude below
    :math:`\tau = 10\, n\, \epsilon\, \|M\|_2` is zero to working precision.
    """
    return _PSD_RTOL * lam.shape[0] * np.finfo(float).eps * float(np.abs(lam).max(initial=0.0))


def psd_sqrt(M: np.ndarray, name: str = "M") -> np.ndarray:
    r"""Lower-triangular root ``L`` of a symmetric positive *semi*-definite ``M`` (L L^T = M).

    Without jitter: :math:`M = V \Lambda V^T` (``eigh``), eigenvalues in
    :math:`[-\tau, \tau]` (:func:`psd_tolerance`) set to zero (the directions
    with no uncertainty are dropped), then :math:`B = V \Lambda^{1/2}` is made
    lower-triangular by one QR of :math:`B^T` (:math:`B B^T = R^T R`, so
    ``L = R^T`` up to column signs, normalized to a non-negative diagonal).
    The zero directions show as zeros on the diagonal of ``L``. An eigenvalue
    below :math:`-\tau` raises :class:`ParameterError` naming it.
    """
    lam, V = np.linalg.eigh(M)
    tol = psd_tolerance(lam)
    if lam.min() < -tol:
        raise ParameterError(f"{name} is not positive semi-definite (smallest eigenvalue {lam.min():.3g}, "
                             f"below the rounding tolerance -{tol:.3g} = -10 n eps |{name}|)")
    B = V * np.sqrt(np.where(lam > tol, lam, 0.0))
    R = qr_upper(np.ascontiguousarray(B.T))
    L = R.T
    return np.ascontiguousarray(L * np.where(np.diagonal(L) < 0.0, -1.0, 1.0))


def as_covariance(M: Any, n: int | None, name: str, *,
                  definite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Validate a covariance matrix; return (symmetrized copy, lower square root).

    Requires shape (n, n) (any n >= 1 if ``n`` is None; a scalar ``s`` means
    ``s I``, 1 x 1 when ``n`` is None), finite entries, symmetry to a
    relative 1e-10, and positive semi-definiteness to rounding
    (:func:`psd_sqrt`); with ``definite=True``, positive definiteness (the
    Cholesky factorization must succeed). The root is the Cholesky factor
    whenever that succeeds (the positive-definite path is unchanged), else
    :func:`psd_sqrt`'s.
    """
    try:
        arr = np.array(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a matrix of numbers: {exc}") from exc
    if arr.ndim == 0:
        arr = arr * np.eye(1 if n is None else n)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0 or (
            n is not None and arr.shape != (n, n)):
        want = f"({n}, {n})" if n is not None else "(m, m) with m >= 1"
        raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ParameterError(f"{name} contains NaN or inf")
    scale = float(np.abs(arr).max())
    asym = float(np.abs(arr - arr.T).max())
    if asym > _SYM_RTOL * max(scale, 1e-300):
        raise ParameterError(f"{name} is not symmetric (max |{name} - {name}^T| = {asym:.3g})")
    arr = 0.5 * (arr + arr.T)
    L, info = chol_lower(arr)
    if info != 0 or not np.diagonal(L).min() > 0.0:
        if definite:
            lam = float(np.linalg.eigvalsh(arr).min())
            raise ParameterError(f"{name} is not positive definite (smallest eigenvalue {lam:.3g})")
        L = psd_sqrt(arr, name)
    return arr, np.ascontiguousarray(L)


def as_sqrt(S: Any, n: int, name: str = "S0") -> np.ndarray:
    """Validate a covariance square root (P = S S^T); return it lower-triangular.

    A square ``S`` that is not lower-triangular is re-triangularized by a
    QR factorization of ``S^T`` (``S S^T = R^T R``). A singular ``S``
    (a positive semi-definite P) is accepted.
    """
    try:
        arr = np.array(S, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a matrix of numbers: {exc}") from exc
    if arr.shape != (n, n):
        raise ShapeError(f"{name} must have shape ({n}, {n}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ParameterError(f"{name} contains NaN or inf")
    if np.any(np.triu(arr, 1)):
        arr = np.ascontiguousarray(qr_upper(arr.T).T)
    return np.ascontiguousarray(arr)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class Estimator(abc.ABC):
    """Base class: construction checks, read-outs, counters, model-call checks.

    Subclasses implement :meth:`predict` and :meth:`update` and store the
    covariance in their own representation (``P`` or its root ``S``);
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
                 nonfinite_measurement: Literal["raise", "skip"] = "raise") -> None:
        if not callable(f):
            raise ParameterError(f"{self.name}: f must be callable f(X, u) -> (N, n), got {type(f).__name__}")
        if not callable(h):
            raise ParameterError(f"{self.name}: h must be callable h(X) -> (N, m), got {type(h).__name__}")
        if nonfinite_measurement not in ("raise", "skip"):
            raise ParameterError(
                f"nonfinite_measurement must be 'raise' or 'skip', got {nonfinite_measurement!r}")
        self.f = f
        self.h = h
        self.nonfinite_measurement = nonfinite_measurement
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

    # --- a known deterministic map of the state ------------------------------
    def relabel(self, g: Callable[[np.ndarray], np.ndarray], jacobian: Any) -> None:
        r"""Carry the current estimate across a known map :math:`x \mapsto g(x)`.

        Used at a support exchange (:mod:`t2biped.exchange`): the impact and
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
        """Latest state estimate (a posteriori after update, a priori after predict)."""
        return self._x

    @property
    def P(self) -> np.ndarray:
        """Covariance of :attr:`x`."""
        return self._to_P(self._cov)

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
    def _eval_f(self, X: np.ndarray, u: Any, check_finite: bool = True) -> np.ndarray:
        """f(X, u) with its shape checked (and finiteness, unless the caller checks its result)."""
        Y = np.asarray(self.f(X, u), dtype=float)
        if Y.shape != X.shape:
            raise ShapeError(f"{self.name}.predict: f(X, u) returned shape {Y.shape}, expected {X.shape}")
        if check_finite:
            self._diagnose("predict", Y, "f(X, u)")
        return Y

    def _eval_h(self, X: np.ndarray, check_finite: bool = True) -> np.ndarray:
        """h(X) with its shape checked (and finiteness, unless the caller checks its result)."""
        Y = np.asarray(self.h(X), dtype=float)
        if Y.shape != (X.shape[0], self._m):
            raise ShapeError(f"{self.name}.update: h(X) returned shape {Y.shape}, "
                             f"expected ({X.shape[0]}, {self._m})")
        if check_finite:
            self._diagnose("update", Y, "h(X)")
        return Y

    def _diagnose(self, step: str, Y: np.ndarray, what: str) -> None:
        """Raise ValueError naming the model if its output ``Y`` has NaN/inf."""
        if not all_finite(Y):
            bad = int((~np.isfinite(Y)).any(axis=1).sum())
            raise ValueError(f"{self.name}.{step}: {what} returned NaN or inf for {bad} of "
                             f"{Y.shape[0]} states; filter state left unchanged")

    def _check_result(self, step: str, x: np.ndarray, cov: np.ndarray,
                      model_out: np.ndarray | None = None, what: str = "") -> None:
        """One cheap finiteness check of a step's result before it is committed.

        On failure, blames the model output if that is where NaN/inf came
        from (ValueError), else raises :class:`NumericalError`.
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
