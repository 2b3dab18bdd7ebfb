r"""Bootstrap (sequential importance resampling) particle filter.

Gordon, Salmond and Smith (1993), with systematic resampling (Kitagawa
1996) when the effective sample size falls low::

    predict:  X_i <- f(X_i, u) + w_i,    w_i ~ N(0, Q)          (one batched call)
    update:   log W_i <- log W_i - 1/2 |sqrt(R)^{-1} (y - h(X_i))|^2,  normalized
              x = sum_i W_i X_i,   P = sum_i W_i (X_i - x)(X_i - x)^T
              if ESS = 1 / sum_i W_i^2 < resample_threshold * N: systematic resampling

With ``proposal="optimal"`` and a linear measurement y = H x + v (pass
``H``), particles are drawn from the optimal importance density
p(x_k | x_{k-1}, y_k) instead of the prior (Doucet, Godsill and Andrieu
2000, sec. II-D)::

    S = H Q H^T + R,  K = Q H^T S^-1,  Sigma = Q - K H Q
    X_i <- f(X_i, u) + K (y - H f(X_i, u)) + chol(Sigma) e_i
    log W_i <- log W_i - 1/2 (y - H f_i)^T S^-1 (y - H f_i)

The weights then depend on the previous particles only, which keeps the
effective sample size up when R is as tight as Q in many dimensions: the
bootstrap filter collapses to one particle there (measured on the biped:
ESS = 1 at every step with Q = R = 1e-3 I in 12 dimensions, and it loses
track).

The read-outs ``x``, ``P`` (and prior/posterior) are the weighted sample
mean and covariance, computed before resampling. Randomness comes only
from a :class:`numpy.random.Generator` (``seed``: an int, a Generator, or
``None`` for fresh entropy); the same seed gives the same numbers.
Weights are kept as logarithms so that they never underflow to an
all-zero set.

BLAS threads. A step is a few large products over the particles; on a small
shared machine OpenBLAS's default threads can make them much slower from
about 2,000 particles on (measured on 2 cores: 0.21 ms a step at 1,000
particles, 7.5 ms at 2,000; with one thread 0.27 ms at 2,000, 0.61 ms at
8,000). ``blas_threads=1`` runs each ``predict`` and ``update`` under
``threadpoolctl``'s limit (about 20 us a call); or set
``OPENBLAS_NUM_THREADS=1`` before Python starts.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Any, ContextManager, Literal

import numpy as np

from ..errors import ParameterError, ShapeError
from ._linalg import solve_lower
from .base import Estimator, MeasurementFunction, NumericalError, ProcessModel, psd_tolerance

# Imports inside functions are lazy on purpose: threadpoolctl is optional.

__all__ = ["ParticleFilter", "systematic_resample"]


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of a systematic resample of normalized ``weights`` (N,).

    One uniform draw u ~ U[0, 1); the N positions (u + i) / N are located in
    the cumulative weights. Each particle i is copied floor(N W_i) or
    floor(N W_i) + 1 times (lowest variance of the standard schemes).
    """
    N = weights.shape[0]
    positions = (rng.random() + np.arange(N)) / N
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0  # guard against rounding: every position finds a particle
    return np.searchsorted(cdf, positions, side="right")


def _generator(seed: Any) -> np.random.Generator:
    """A Generator from ``seed`` (None, an int >= 0, a Generator, a
    SeedSequence or a BitGenerator), or a ParameterError naming ``seed``
    (numpy's own errors say neither which argument nor what is allowed)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, (np.random.SeedSequence, np.random.BitGenerator)):
        return np.random.default_rng(seed)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"seed must be None, an integer >= 0 or a numpy.random.Generator, "
                             f"got {type(seed).__name__} {seed!r:.60}")
    if seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed}")
    return np.random.default_rng(int(seed))


class ParticleFilter(Estimator):
    """Bootstrap particle filter; see the module docstring.

    Parameters
    ----------
    f, h, Q, R, x0, P0, S0, nonfinite_measurement
        As for :class:`~t2biped.estimation.ukf.UKF`. The initial particles
        are drawn from N(x0, P0).
    n_particles : int
        Number of particles N (paper: 200).
    seed : int, numpy.random.Generator or None
        Source of randomness.
    resample_threshold : float
        Resample when ESS < resample_threshold * N (in [0, 1]; 0 never, 1 always).
    proposal : {"bootstrap", "optimal"}
        Importance density: the prior (Gordon et al. 1993) or, for a linear
        measurement ``H``, the optimal one (see the module docstring).
    H : (m, n) array, optional
        Measurement matrix, required by ``proposal="optimal"``; ``h`` must
        equal ``X @ H.T`` (checked on the initial particles).
    blas_threads : int, optional
        Limit BLAS to this many threads during each step (threadpoolctl;
        see the module doc). ``None`` (default) leaves BLAS as it is.

    Attributes
    ----------
    particles : (N, n) array
        Current particles (read-only).
    weights : (N,) array
        Current normalized weights.
    ess : float
        Effective sample size after the last update (before resampling).
    n_resamples : int
        Number of resampling steps so far.
    """

    name = "ParticleFilter"

    def __init__(self, f: ProcessModel, h: MeasurementFunction, Q: Any, R: Any, x0: Any,
                 P0: Any = None, n_particles: int = 200, seed: int | np.random.Generator | None = None, *,
                 S0: Any = None, resample_threshold: float = 0.5,
                 proposal: Literal["bootstrap", "optimal"] = "bootstrap", H: Any = None,
                 nonfinite_measurement: Literal["raise", "skip"] = "raise",
                 blas_threads: int | None = None) -> None:
        if isinstance(n_particles, bool) or int(n_particles) != n_particles or n_particles < 2:
            raise ParameterError(f"n_particles must be an integer >= 2, got {n_particles!r}")
        if not (0.0 <= float(resample_threshold) <= 1.0):
            raise ParameterError(f"resample_threshold must be in [0, 1], got {resample_threshold}")
        self.n_particles = int(n_particles)
        self.resample_threshold = float(resample_threshold)
        self.rng = _generator(seed)
        self.ess = float(self.n_particles)
        self.n_resamples = 0
        if proposal not in ("bootstrap", "optimal"):
            raise ParameterError(f"proposal must be 'bootstrap' or 'optimal', got {proposal!r}")
        if proposal == "optimal" and H is None:
            raise ParameterError("proposal='optimal' needs the linear measurement matrix H")
        self.proposal = proposal
        if blas_threads is not None and (isinstance(blas_threads, bool) or not isinstance(blas_threads, (int, np.integer))
                                         or blas_threads < 1):
            raise ParameterError(f"blas_threads must be None or an integer >= 1, got {blas_threads!r}")
        self.blas_threads = None if blas_threads is None else int(blas_threads)
        self._pool: Any = None
        super().__init__(f, h, Q, R, x0, P0, S0=S0, nonfinite_measurement=nonfinite_measurement)
        self._Xf: np.ndarray | None = None
        if proposal == "optimal":
            H = np.asarray(H, dtype=float)
            n = self._particles.shape[1]
            Y = self._eval_h(self._particles)
            if H.ndim != 2 or H.shape != (Y.shape[1], n):
                raise ParameterError(f"H must have shape ({Y.shape[1]}, {n}), got {H.shape}")
            if not np.allclose(Y, self._particles @ H.T, rtol=1e-9, atol=1e-12):
                raise ParameterError("h(X) differs from X @ H.T: the optimal proposal needs a linear h")
            self._H = H

    def _init_state(self, x0: np.ndarray, P0: np.ndarray, S0: np.ndarray) -> None:
        N, n = self.n_particles, x0.shape[0]
        particles = x0 + self.rng.standard_normal((N, n)) @ S0.T
        particles.flags.writeable = False
        self._particles = particles
        self._logw = np.full(N, -np.log(N))
        x0.flags.writeable = False
        P0.flags.writeable = False
        self._x = self._x_prior = self._x_post = x0
        self._cov = self._cov_prior = self._cov_post = P0

    def relabel(self, g, jacobian) -> None:
        """Carry the particles across a known map x -> g(x) (see
        :meth:`Estimator.relabel`): each particle is mapped exactly, the
        weights are unchanged, and the mean and covariance are their moments.
        ``jacobian`` is only checked for its shape (the map needs none)."""
        J = np.asarray(jacobian, dtype=float)
        if J.shape != (self._n, self._n):
            raise ShapeError(f"{self.name}.relabel: jacobian must be ({self._n}, {self._n}), got {J.shape}")
        X = np.array([g(p) for p in self._particles], dtype=float)
        x, P = self._moments(X, self.weights)
        self._check_finite(f"{self.name}.relabel", x, P)
        X.flags.writeable = False
        self._particles = X
        if getattr(self, "_Xf", None) is not None:
            self._Xf = np.array([g(p) for p in self._Xf], dtype=float)
        x.flags.writeable = False
        P.flags.writeable = False
        self._x = self._x_prior = self._x_post = x
        self._cov = self._cov_prior = self._cov_post = P

    def _blas_limit(self) -> ContextManager[Any]:
        """threadpoolctl's BLAS limit for one step, or a no-op (``blas_threads=None``)."""
        if self.blas_threads is None:
            return contextlib.nullcontext()
        if self._pool is None:
            try:
                from threadpoolctl import ThreadpoolController
            except ImportError:
                warnings.warn("ParticleFilter(blas_threads=...): threadpoolctl is not installed, BLAS threads "
                              "are not limited (pip install threadpoolctl, or set OPENBLAS_NUM_THREADS)",
                              RuntimeWarning, stacklevel=3)
                self.blas_threads = None
                return contextlib.nullcontext()
            self._pool = ThreadpoolController()    # after numpy/scipy loaded their BLAS
        return self._pool.limit(limits=self.blas_threads, user_api="blas")

    def _set_x(self, x: np.ndarray) -> None:
        raise ParameterError("ParticleFilter: x is the particles' weighted mean and cannot be set; "
                             "build a new filter from (x0, P0)")

    def _set_cov(self, P: np.ndarray, L: np.ndarray) -> None:
        raise ParameterError("ParticleFilter: P is the particles' weighted covariance and cannot be set; "
                             "build a new filter from (x0, P0)")

    @property
    def particles(self) -> np.ndarray:
        """Current particles (N, n)."""
        return self._particles

    @property
    def weights(self) -> np.ndarray:
        """Current normalized weights (N,)."""
        w = np.exp(self._logw - self._logw.max())
        return w / w.sum()

    @staticmethod
    def _moments(X: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = w @ X
        D = X - x
        P = D.T @ (w[:, None] * D)
        return x, 0.5 * (P + P.T)

    def predict(self, u: Any = None) -> None:
        """Propagate every particle through f and add process noise N(0, Q)."""
        with self._blas_limit():
            self._predict(u)

    def _predict(self, u: Any) -> None:
        Xf = self._eval_f(self._particles, u)
        X = Xf + self.rng.standard_normal(Xf.shape) @ self._sqrtQ.T
        x, P = self._moments(X, self.weights)
        self._check_finite("ParticleFilter.predict", x, P)
        X.flags.writeable = False
        self._particles = X
        # the optimal proposal redraws from f(X) once y is known
        self._Xf = Xf if self.proposal == "optimal" else None
        self._commit_prior(x, P)

    @staticmethod
    def _sigma_root(Sigma: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """A root of the optimal proposal's covariance Sigma = Q - K H Q (PSD; singular with a singular Q).

        Cholesky when it succeeds (unchanged path); else eigenvalues within
        the rounding of the subtraction, 10 n eps |Q|_2, of zero are zeroed.
        """
        try:
            return np.linalg.cholesky(Sigma)
        except np.linalg.LinAlgError:
            pass
        lam, V = np.linalg.eigh(Sigma)
        tol = psd_tolerance(np.linalg.eigvalsh(Q))
        if lam.min() < -tol:
            raise NumericalError(f"ParticleFilter: the optimal proposal's covariance is indefinite "
                                 f"(eigenvalue {lam.min():.3g} below -{tol:.3g}); filter state left unchanged")
        return V * np.sqrt(np.clip(lam, 0.0, None))

    def _optimal_draw(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Particles from p(x_k | x_{k-1}, y_k) and their log-weight increments."""
        H, Q, R = self._H, self.Q, self.R
        S = H @ Q @ H.T + R
        L_S = np.linalg.cholesky(S)
        K = np.linalg.solve(S, H @ Q).T  # Q H^T S^-1 (S, Q symmetric)
        Sigma = Q - K @ H @ Q
        L_Sigma = self._sigma_root(0.5 * (Sigma + Sigma.T), Q)
        residual = y - self._Xf @ H.T  # (N, m)
        X = self._Xf + residual @ K.T + self.rng.standard_normal(self._Xf.shape) @ L_Sigma.T
        z = solve_lower(L_S, np.ascontiguousarray(residual.T))
        return X, -0.5 * np.einsum("ij,ij->j", z, z)

    def update(self, y: Any) -> None:
        """Reweight by the Gaussian likelihood of ``y``; resample on low ESS."""
        with self._blas_limit():
            self._update(y)

    def _update(self, y: Any) -> None:
        y = self._measurement(y)
        if y is None:
            self._skip_update()
            return
        if self._Xf is not None:
            X, increment = self._optimal_draw(y)
            logw = self._logw + increment
        else:
            X = self._particles
            Y = self._eval_h(X)
            z = solve_lower(self._sqrtR, np.ascontiguousarray((y - Y).T))  # (m, N) whitened residuals
            logw = self._logw - 0.5 * np.einsum("ij,ij->j", z, z)
        logw = logw - logw.max()
        w = np.exp(logw)
        total = w.sum()
        w /= total
        logw -= np.log(total)
        x, P = self._moments(X, w)
        self._check_finite("ParticleFilter.update", x, P)
        ess = 1.0 / float(w @ w)
        if ess < self.resample_threshold * self.n_particles:
            idx = systematic_resample(w, self.rng)
            X = X[idx]
            X.flags.writeable = False
            logw = np.full(self.n_particles, -np.log(self.n_particles))
            self.n_resamples += 1
        self.ess = ess
        X.flags.writeable = False
        self._particles = X
        self._logw = logw
        self._Xf = None
        self._commit_post(x, P)
