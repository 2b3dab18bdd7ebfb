r"""Discrete process and measurement models of the biped (paper eq. 12-16).

Process model. The state is :math:`x = [q, \dot q]` (2 nv; 12 for the
stance-rooted biped of :func:`t2biped.robot.model.stance_model`), the input the
joint torque :math:`\tau` (nv), held constant over the sample time
:math:`T` (zero-order hold). The continuous dynamics

.. math::  \dot x = g(x, \tau) = [\dot q,\; \mathrm{ABA}(q, \dot q, \tau)],
   \qquad \ddot q = M(q)^{-1} (\tau - C(q, \dot q) \dot q - G(q)),

(Pinocchio's articulated-body algorithm) are integrated over :math:`T`
by an explicit Runge-Kutta method with ``substeps`` equal steps, giving

.. math::  x(k+1) = f(x(k), \tau(k)) + w(k)

(the noise :math:`w` is added by the caller, e.g. the simulator or the
filter's Q). :class:`BipedProcess` evaluates ``f`` on a *batch* of states
(N, 12) in one call, as the filters need (2n + 1 sigma points, or the
particles). The cost is ``N * stages * substeps`` ABA evaluations; all
other arithmetic is vectorized over the batch. ``pin.aba`` itself is
per-state in Python (about 2.1 us a call for this 6-DoF model, 2.4 us in
a Python loop); Pinocchio 3+ also has ``pin.abaInParallel`` over a
``pin.ModelPool``, one C++ call per batch (about 1.5 us per state with one
thread), which is used when available (``aba_backend``). With the default
DP5 x 2 (12 evaluations per state), f on the SRUKF's 25 sigma points costs
about 0.5 ms; computing M and h by CRBA/RNEA and solving in NumPy would
need two Pinocchio calls per state instead of one, so it is not cheaper.

Accuracy (measured by ``tests/test_dynamics.py`` against SciPy's
``solve_ivp`` DOP853 at rtol 1e-10, atol 1e-12, on bent single-support
configurations with the compensating torque and joint rates up to 2 rad/s):
see :data:`DEFAULT_SUBSTEPS` for the numbers behind the default. The bar
is a per-step angle error below 1e-6 rad.

Jacobians (for the EKF): :meth:`BipedProcess.jacobian` differentiates the
discrete map *exactly* (up to rounding) by the chain rule through every
Runge-Kutta stage, with the stage derivatives from Pinocchio's analytical
ABA derivatives (``pin.computeABADerivatives``: dqdd/dq, dqdd/dv,
dqdd/dtau = M^-1). :meth:`BipedProcess.fd_jacobian` is the central
finite-difference alternative used to test it.

Measurement model. :class:`MeasurementModel` is :math:`y = C x + v` with
a selection matrix ``C`` (default the identity: the paper's
:math:`y(k) = x(k) + v(k)`; a list of indices measures only those
components, e.g. the joint angles).

Neither class is thread-safe (each holds one ``pinocchio.Data``).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from ..errors import ParameterError, ShapeError
from ..robot.model import stance_model
from .tableaus import TABLEAUS, RungeKuttaTableau

__all__ = ["BipedProcess", "MeasurementModel", "TABLEAUS", "DEFAULT_DT", "DEFAULT_SUBSTEPS",
           "DEFAULT_INTEGRATOR", "RungeKuttaTableau", "ABA_BACKENDS"]

#: Sample time T (s) of the paper (Section 5): torque held over one sample.
DEFAULT_DT: float = 0.025
#: Integrator of the process model (explicit Runge-Kutta, see :data:`TABLEAUS`).
DEFAULT_INTEGRATOR: str = "dp5"
#: Integrator steps per sample. Worst per-sample angle error against DOP853
#: (rtol 1e-10, atol 1e-12), measured by ``tests/test_dynamics.py`` on 8 bent
#: single-support states near q = [0.1, -0.3, 0.2, -0.3, 0.5, -0.2] rad with
#: the compensating torque tau = RNEA(q, qdot, 0) and joint rates ~N(0, s^2),
#: s = 0 ... 2 rad/s (the swing leg moves at 1-2 rad/s in a 1 s step):
#:
#: ===========  ===========  ===========  ==============
#: integrator   s <= 0.5      s = 1 ... 2  ABA per state
#: ===========  ===========  ===========  ==============
#: DP5 x 1      2.9e-7 rad   5.8e-6 rad    6
#: DP5 x 2      2.5e-9 rad   1.7e-7 rad   12  (default)
#: RK4 x 2      1.6e-6 rad   4.4e-5 rad    8
#: RK4 x 4      1.1e-7 rad   3.3e-6 rad   16
#: ===========  ===========  ===========  ==============
#:
#: The light swing foot and the stance leg's inverted-pendulum mode
#: (|lambda| ~ 30 1/s, |lambda T| ~ 0.8) make one sample a stiff-ish step.
#: DP5 x 2 is the cheapest tested choice under the 1e-6 rad bar at
#: gait-level rates, with a 6x margin; velocity error <= 5e-5 rad/s.
DEFAULT_SUBSTEPS: int = 2


#: Batched ABA backends: "pool" = ``pin.abaInParallel`` over a ``pin.ModelPool``
#: (one C++ call per batch; ~1.4 us per state for the 6-DoF biped with one
#: thread), "loop" = a Python loop of ``pin.aba`` (~2.4 us per state).
#: "auto" picks "pool" when this Pinocchio build has it.
ABA_BACKENDS = ("auto", "pool", "loop")


try:  # NumPy's C einsum without the Python wrapper's argument handling (~2.5 us a call); the same loop
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - another NumPy layout
    _einsum = np.einsum


def _weighted_sum(x: np.ndarray, weights: np.ndarray, K: np.ndarray, acc: np.ndarray,
                  out: np.ndarray) -> np.ndarray:
    """x + sum_j weights[j] K[j] into ``out`` (``out`` may be ``x``); K (s, M), x, acc, out (M,).

    Elementwise, never a BLAS product (BLAS rounds a column by where it falls in the batch:
    vector body or tail, with or without FMA). ``einsum`` accumulates in j, element by element,
    from 0: ``w_0 K_0 + w_1 K_1 + ...`` in that order (a zero weight adds +-0 to a finite sum),
    so a run gives the same numbers alone and in any batch, and the term-by-term sum's."""
    if not weights.size:
        return np.add(x, 0.0, out=out)
    _einsum("j,jm->m", weights, K[:weights.size], out=acc)
    return np.add(x, acc, out=out)


def _default_model() -> pin.Model:

    return stance_model()


class BipedProcess:
    r"""Batched discrete process model :math:`x(k+1) = f(x(k), \tau(k))`.

    Parameters
    ----------
    model : pinocchio.Model, optional
        Any Pinocchio model whose configuration space is Euclidean
        (``nq == nv``: revolute/prismatic joints, fixed base). Default:
        :func:`t2biped.robot.model.stance_model` (6 DoF, stance foot welded).
    dt : float
        Sample time T (s) over which the torque is held (default 0.025 s).
    substeps : int
        Equal integrator steps per sample (default :data:`DEFAULT_SUBSTEPS`).
    integrator : {"dp5", "tsit5", "rk6", "rk4", "rk2", "euler"}
        Explicit Runge-Kutta method (default :data:`DEFAULT_INTEGRATOR`).
    aba_backend : {"auto", "pool", "loop"}
        How a batch of ABA evaluations is run (see :data:`ABA_BACKENDS`).
    aba_threads : int
        Threads for the "pool" backend. Default 1: 2 OpenMP threads made a 25-state
        batch ~30x *slower* on the 2-core test machine (~1 ms vs 36 us).

    Calling ``proc(X, u)``: ``X`` (N, 2 nv) or (2 nv,) states [q (rad),
    qdot (rad/s)]; ``u`` torque (N·m), (nv,) for all states or (N, nv) per
    state. Returns the states one sample later, same shape as ``X``.
    """

    def __init__(self, model: pin.Model | None = None, dt: float = DEFAULT_DT,
                 substeps: int = DEFAULT_SUBSTEPS, integrator: str = DEFAULT_INTEGRATOR,
                 aba_backend: str = "auto", aba_threads: int = 1) -> None:
        model = _default_model() if model is None else model
        if not isinstance(model, pin.Model):
            raise ParameterError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        if model.nq != model.nv:
            raise ParameterError(
                f"BipedProcess needs a Euclidean configuration space (nq == nv); model has nq={model.nq}, "
                f"nv={model.nv} (free-flyer/continuous joints would need pin.integrate)")
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt must be a positive number of seconds, got {dt}")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ParameterError(f"substeps must be a positive integer, got {substeps!r}")
        if integrator not in TABLEAUS:
            raise ParameterError(f"integrator must be one of {sorted(TABLEAUS)}, got {integrator!r}")
        if aba_backend not in ABA_BACKENDS:
            raise ParameterError(f"aba_backend must be one of {ABA_BACKENDS}, got {aba_backend!r}")
        if isinstance(aba_threads, bool) or int(aba_threads) != aba_threads or aba_threads < 1:
            raise ParameterError(f"aba_threads must be a positive integer, got {aba_threads!r}")
        has_pool = hasattr(pin, "abaInParallel") and hasattr(pin, "ModelPool")
        if aba_backend == "pool" and not has_pool:
            raise ParameterError("aba_backend='pool' needs pin.abaInParallel (Pinocchio >= 3 with OpenMP)")
        if aba_backend == "auto":
            aba_backend = "pool" if has_pool else "loop"
        self.aba_backend = aba_backend
        self.aba_threads = int(aba_threads)
        self._pool = pin.ModelPool(model, self.aba_threads) if aba_backend == "pool" else None
        self.model = model
        self.data = model.createData()
        self.dt = dt
        self.substeps = int(substeps)
        self.integrator = integrator
        self.tableau = TABLEAUS[integrator]
        self.nv = model.nv
        self.nx = 2 * model.nv
        self.nu = model.nv
        self._stage_weights: tuple[list, np.ndarray] | None = None
        self.n_aba_calls = 0
        """Running count of ``pin.aba`` calls (for cost accounting)."""

    def __repr__(self) -> str:
        return (f"BipedProcess(model={self.model.name!r}, dt={self.dt}, substeps={self.substeps}, "
                f"integrator={self.integrator!r}, aba_backend={self.aba_backend!r})")

    @property
    def aba_calls_per_state(self) -> int:
        """ABA evaluations per state per sample: stages x substeps."""
        return self.tableau.stages * self.substeps

    # --- input checks --------------------------------------------------------
    def _states(self, X: Any) -> tuple[np.ndarray, bool]:
        X = np.asarray(X, dtype=float)
        single = X.ndim == 1
        X2 = X[None, :] if single else X
        if X2.ndim != 2 or X2.shape[1] != self.nx:
            raise ShapeError(f"states must have shape (N, {self.nx}) or ({self.nx},), got {X.shape}")
        return X2, single

    def _torque(self, u: Any, N: int) -> np.ndarray:
        if u is None:
            raise ParameterError("BipedProcess needs the held torque u (nv,) or (N, nv); got None")
        u = np.asarray(u, dtype=float)
        if u.shape != (self.nu,) and u.shape != (N, self.nu):
            raise ShapeError(f"torque must have shape ({self.nu},) or ({N}, {self.nu}), got {u.shape}")
        if not np.isfinite(u).all():
            raise ValueError("torque contains NaN or inf")
        return u

    # --- dynamics --------------------------------------------------------------
    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations (rad/s^2) by ABA for a batch: q, v (N, nv); tau (nv,) or (N, nv)."""
        N = q.shape[0]
        out = np.empty((N, self.nv))
        if tau.ndim == 1:
            tau = np.repeat(tau[None, :], N, axis=0)
        self._acceleration_into(q, v, tau, out)
        return out

    def _acceleration_into(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray) -> None:
        """:meth:`acceleration` written into ``out`` (N, nv), which may be a strided view; tau (N, nv)."""
        if self._pool is not None:
            # Pinocchio takes (nv, N) column batches: the transposes of row-major (N, nv) arrays
            # or of their column slices (an outer stride); it writes into out's transpose.
            pin.abaInParallel(self.aba_threads, self._pool, q.T, v.T, tau.T, out.T)
        else:
            aba, model, data = pin.aba, self.model, self.data
            for i in range(q.shape[0]):
                out[i] = aba(model, data, q[i], v[i], tau[i])
        self.n_aba_calls += q.shape[0]

    def continuous(self, X: Any, u: Any) -> np.ndarray:
        """Continuous-time state derivative g(x, tau) = [qdot, qddot], batched like __call__."""
        X2, single = self._states(X)
        u = self._torque(u, X2.shape[0])
        nv = self.nv
        qdd = self.acceleration(np.ascontiguousarray(X2[:, :nv]), np.ascontiguousarray(X2[:, nv:]), u)
        out = np.concatenate((X2[:, nv:], qdd), axis=1)
        return out[0] if single else out

    def __call__(self, X: Any, u: Any) -> np.ndarray:
        """f(X, u): states one sample T later; (N, 2 nv) -> (N, 2 nv) (or (2 nv,) -> (2 nv,)).

        ``substeps`` explicit RK steps of size h = dt / substeps; stage i is
        x_i = x + h sum_j a_ij k_j, k_i = [qdot_i, ABA(q_i, qdot_i, u)];
        x <- x + h sum_i b_i k_i. One batched ABA per stage.
        """
        X2, single = self._states(X)
        u = self._torque(u, X2.shape[0])
        u = np.repeat(u[None, :], X2.shape[0], axis=0) if u.ndim == 1 else u  # (N, nv) for every stage
        x = self._integrate(np.array(X2), u)
        return x[0] if single else x

    def _weights(self) -> tuple[list, np.ndarray]:
        """h a_ij per stage (stage i: the first i weights) and h b_i (built once)."""
        if self._stage_weights is None:
            h = self.dt / self.substeps
            ha, hb = h * self.tableau.a, h * self.tableau.b
            self._stage_weights = ([np.ascontiguousarray(ha[i, :i]) for i in range(self.tableau.stages)],
                                   np.ascontiguousarray(hb))
        return self._stage_weights

    def _integrate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The RK steps of :meth:`__call__` on ``x`` (N, 2 nv, its own: updated in place), ``u``
        (N, nv): stage sums by :func:`_weighted_sum` into buffers made once per call; ABA reads
        the stage state's column slices and writes into the stage's slot of K."""
        N, nv, stages = x.shape[0], self.nv, self.tableau.stages
        rows, final = self._weights()
        K = np.empty((stages, N, self.nx))
        xi, acc = np.empty_like(x), np.empty(x.size)
        K_flat, x_flat, xi_flat = K.reshape(stages, -1), x.reshape(-1), xi.reshape(-1)
        slots = [(K[i, :, :nv], K[i, :, nv:]) for i in range(stages)]
        halves = ((x[:, :nv], x[:, nv:]), (xi[:, :nv], xi[:, nv:]))  # stage 0 reads x, the others xi
        # the (nv, N) column batches Pinocchio takes: transposed views, made once
        halves_t = tuple((q.T, v.T) for q, v in halves)
        slots_t = [a.T for _, a in slots]
        u_t, pool, aba = u.T, self._pool, pin.abaInParallel
        for _ in range(self.substeps):
            for i, weights in enumerate(rows):
                if i:
                    _weighted_sum(x_flat, weights, K_flat, acc, xi_flat)
                np.copyto(slots[i][0], halves[i > 0][1])
                if pool is not None:
                    q_t, v_t = halves_t[i > 0]
                    aba(self.aba_threads, pool, q_t, v_t, u_t, slots_t[i])
                else:
                    q, v = halves[i > 0]
                    self._acceleration_into(q, v, u, slots[i][1])
            _weighted_sum(x_flat, final, K_flat, acc, x_flat)
        if pool is not None:
            self.n_aba_calls += N * stages * self.substeps
        return x

    step = __call__

    # --- Jacobians ---------------------------------------------------------------
    def jacobian(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """(F_x, F_u) = (df/dx (2nv, 2nv), df/du (2nv, nv)) of the discrete map at one state.

        Exact derivative of the integrator's map (not of the exact flow):
        the chain rule through each stage x_i = x + h sum_j a_ij k_j,
        k_i = g(x_i, u), with dg/dx = [[0, I], [dqdd/dq, dqdd/dv]] and
        dg/du = [[0], [M^-1]] from ``pin.computeABADerivatives``.
        """
        X2, single = self._states(x)
        if not single and X2.shape[0] != 1:
            raise ShapeError("jacobian takes one state (2 nv,)")
        u = self._torque(u, 1)
        u = u.reshape(-1) if u.ndim == 2 else u
        nv, nx = self.nv, self.nx
        tab = self.tableau
        h = self.dt / self.substeps
        x_cur = X2[0].copy()
        Jx = np.eye(nx)              # d x_cur / d x0
        Ju = np.zeros((nx, nv))      # d x_cur / d u
        I_nv = np.eye(nv)
        model, data = self.model, self.data
        for _ in range(self.substeps):
            ks: list[np.ndarray] = []
            dks_x: list[np.ndarray] = []   # d k_i / d x_cur
            dks_u: list[np.ndarray] = []   # d k_i / d u (x_cur held)
            for i in range(tab.stages):
                xi = x_cur.copy()
                dxi_x = np.eye(nx)
                dxi_u = np.zeros((nx, nv))
                for a_ij, kj, dkj_x, dkj_u in zip(tab.a[i, :i], ks, dks_x, dks_u):
                    if a_ij:
                        xi += (h * a_ij) * kj
                        dxi_x += (h * a_ij) * dkj_x
                        dxi_u += (h * a_ij) * dkj_u
                q_i, v_i = xi[:nv], xi[nv:]
                dq, dv, dtau = pin.computeABADerivatives(model, data, q_i, v_i, u)
                a_i = data.ddq.copy()
                self.n_aba_calls += 1
                Gx = np.zeros((nx, nx))
                Gx[:nv, nv:] = I_nv
                Gx[nv:, :nv] = dq
                Gx[nv:, nv:] = dv
                Gu = np.zeros((nx, nv))
                Gu[nv:] = dtau
                ks.append(np.concatenate((v_i, a_i)))
                dks_x.append(Gx @ dxi_x)
                dks_u.append(Gx @ dxi_u + Gu)
            step_x = np.eye(nx)
            step_u = np.zeros((nx, nv))
            for b_i, ki, dki_x, dki_u in zip(tab.b, ks, dks_x, dks_u):
                if b_i:
                    x_cur = x_cur + (h * b_i) * ki
                    step_x += (h * b_i) * dki_x
                    step_u += (h * b_i) * dki_u
            Ju = step_x @ Ju + step_u
            Jx = step_x @ Jx
        return Jx, Ju

    def state_jacobian(self, x: Any, u: Any) -> np.ndarray:
        """F_x = df/dx (2nv, 2nv) only: the ``F_jac(x, u)`` the EKF takes."""
        return self.jacobian(x, u)[0]

    def fd_jacobian(self, x: Any, u: Any, rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """(F_x, F_u) by central finite differences, in one batched call of f.

        Step ``rel_step * max(1, |z_j|)`` per component; truncation error
        O(step^2), rounding O(eps / step).
        """
        X2, single = self._states(x)
        x0 = X2[0]
        u0 = self._torque(u, 1).reshape(-1)
        nx, nu = self.nx, self.nu
        z = np.concatenate((x0, u0))
        hz = rel_step * np.maximum(1.0, np.abs(z))
        hz = (z + hz) - z
        nz = nx + nu
        Z = np.tile(z, (2 * nz, 1))
        idx = np.arange(nz)
        Z[idx, idx] += hz
        Z[nz + idx, idx] -= hz
        Y = self(Z[:, :nx], Z[:, nx:])
        J = ((Y[:nz] - Y[nz:]) / (2.0 * hz[:, None])).T
        return J[:, :nx], J[:, nx:]


class MeasurementModel:
    r"""Linear measurement :math:`y = C x` (plus the caller's noise v), batched.

    Parameters
    ----------
    selection : None, sequence of int, or (m, n) array
        ``None``: C = I (the paper's y(k) = x(k) + v(k)); indices: those
        components of x (e.g. ``range(6)`` for the joint angles only); a
        matrix: C itself.
    dim_x : int
        State dimension n (default 12).
    """

    def __init__(self, selection: Sequence[int] | np.ndarray | None = None, dim_x: int = 12) -> None:
        if isinstance(dim_x, bool) or int(dim_x) != dim_x or dim_x < 1:
            raise ParameterError(f"dim_x must be a positive integer, got {dim_x!r}")
        dim_x = int(dim_x)
        if selection is None:
            C = np.eye(dim_x)
        else:
            sel = np.asarray(selection)
            if sel.ndim == 1:
                if sel.size == 0 or not np.issubdtype(sel.dtype, np.integer):
                    raise ParameterError("selection indices must be a non-empty sequence of integers")
                if sel.min() < 0 or sel.max() >= dim_x:
                    raise ParameterError(f"selection indices must lie in [0, {dim_x}), got {sel.tolist()}")
                C = np.eye(dim_x)[sel]
            elif sel.ndim == 2:
                if sel.shape[1] != dim_x or sel.shape[0] < 1:
                    raise ShapeError(f"selection matrix must have shape (m, {dim_x}), got {sel.shape}")
                C = np.array(sel, dtype=float)
                if not np.isfinite(C).all():
                    raise ParameterError("selection matrix contains NaN or inf")
            else:
                raise ShapeError(f"selection must be None, indices or a matrix, got shape {sel.shape}")
        C = np.ascontiguousarray(C)
        C.flags.writeable = False
        self.C = C
        self._Ct = np.ascontiguousarray(C.T)
        self.dim_x = dim_x
        self.dim_z = C.shape[0]

    def __repr__(self) -> str:
        return f"MeasurementModel(dim_z={self.dim_z}, dim_x={self.dim_x})"

    def __call__(self, X: Any) -> np.ndarray:
        """h(X) = X C^T: (N, n) -> (N, m), or (n,) -> (m,)."""
        X = np.asarray(X, dtype=float)
        if X.shape[-1] != self.dim_x or X.ndim not in (1, 2):
            raise ShapeError(f"states must have shape (N, {self.dim_x}) or ({self.dim_x},), got {X.shape}")
        return X @ self._Ct

    def jacobian(self, x: Any = None) -> np.ndarray:
        """dh/dx = C (m, n), the same everywhere: the ``H_jac(x)`` the EKF takes."""
        return self.C
