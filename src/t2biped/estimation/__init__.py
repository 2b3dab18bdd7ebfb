"""State estimators with one interface: SRUKF, UKF, EKF and a particle filter.

All four estimate ``x(k+1) = f(x(k), u(k)) + w(k)``, ``y(k) = h(x(k)) + v(k)``
with additive Gaussian noise ``w ~ N(0, Q)``, ``v ~ N(0, R)`` on *any*
model given as batched callables (``f(X, u)``: (N, n) -> (N, n);
``h(X)``: (N, n) -> (N, m)); see :mod:`.base` for the shared life cycle
(``predict(u)``, ``update(y)``, ``x``/``P``, ``x_prior``/``P_prior``,
``x_post``/``P_post``) and the bad-input rules.

=====================  ==========================================================
:class:`SRUKF`         square-root UKF, van der Merwe and Wan (2001) -- the paper's
:class:`UKF`           full-covariance UKF (same sigma points; the SRUKF's reference)
:class:`EKF`           extended KF, analytic or batched finite-difference Jacobians
:class:`ParticleFilter` bootstrap PF, systematic resampling, seeded
:func:`cholupdate`     rank-k Cholesky update/downdate (SciPy has none)
:class:`BatchSRUKF`    B runs of the SRUKF / UKF / EKF in lockstep (:mod:`.batch`):
:class:`BatchUKF`      one model call per step for all runs, stacked linear algebra,
:class:`BatchEKF`      a mask of active runs, per-run recovery and counters
=====================  ==========================================================

Benchmarks: :mod:`t2biped.estimation.bench` (``t2biped bench estimators``).
"""

from .base import Estimator, NumericalError
from .batch import BatchEKF, BatchSRUKF, BatchStepError, BatchUKF, jacobian_per_run
from .cholupdate import CholeskyUpdateError, cholupdate, nearest_pd_cholesky
from .ekf import EKF
from .pf import ParticleFilter, systematic_resample
from .sigma_points import MerweWeights, merwe_weights, sigma_points, unscented_mean
from .srukf import SRUKF
from .ukf import UKF

__all__ = [
    "Estimator", "NumericalError", "SRUKF", "UKF", "EKF", "ParticleFilter",
    "CholeskyUpdateError", "cholupdate", "nearest_pd_cholesky", "systematic_resample",
    "MerweWeights", "merwe_weights", "sigma_points", "unscented_mean",
    "BatchSRUKF", "BatchUKF", "BatchEKF", "BatchStepError", "jacobian_per_run",
]
