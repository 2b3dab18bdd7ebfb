"""The parts of the Figure 2 loop, built from a :class:`~t2biped.loop.config.SimConfig`:
the estimators (one per run, or one batched filter for a batch), the fuzzy
trunk compensator, the plant, and the covariances of the noise readings.

:mod:`t2biped.sim` imports these; ``t2biped.experiments.timing`` wraps
nothing: a timer is a wrapper passed to the loop (``estimator_wrapper``).
"""

from __future__ import annotations

import functools
import math
import os
from typing import Sequence

import numpy as np
import pinocchio as pin

from ..choices import is_preset_file
from ..control.trunk import FrameMap, TrunkCompensator, paper_frame_map
from ..dynamics.process import BipedProcess
from ..estimation import EKF, SRUKF, UKF, ParticleFilter
from ..estimation.batch import BatchEKF, BatchSRUKF, BatchUKF, jacobian_per_run
from ..fuzzy import load_preset
from ..gaits.paper_step import GaitParams
from ..robot.model import mass_matrix
from .config import SimConfig
from .registry import ESTIMATOR_KINDS, controller_kind, estimator_kind, plant_kind, resolve

__all__ = ["torque_noise", "make_estimator", "make_batch_estimator", "make_run_batch_estimator", "make_flc", "make_plant",
           "BATCHED_ESTIMATORS", "srukf", "ukf", "ekf", "particle_filter", "optimal_particle_filter",
           "batch_srukf", "batch_ukf", "batch_ekf"]


def _noise_covariances(config: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    q_diag = np.concatenate([np.full(6, config.process_noise), np.full(6, config.rate_noise)])
    r_diag = np.full(12, config.measurement_noise)
    return q_diag, r_diag


def torque_noise(config: SimConfig, model: pin.Model, x0: np.ndarray,
                 tau0: np.ndarray, process=None) -> tuple[np.ndarray, np.ndarray]:
    r"""The ``torque`` reading: per-joint disturbance std (N m) and the Q it induces.

    The disturbance :math:`\delta\tau(k) \sim N(0, \Sigma_\tau)`,
    :math:`\Sigma_\tau = \mathrm{diag}(\sigma_j^2)`, is held over the sample
    like the control torque. Default scale: :math:`\sigma_j =
    \sqrt{q_r}\, M_{jj}(q_0) / T` with :math:`q_r` the paper's rate variance
    (1e-3): over one sample its direct effect on joint j's rate, the other
    joints locked, :math:`\sigma_j T / M_{jj}`, is the paper's 0.032 rad/s;
    the angles move only as the dynamics integrate that (about T/2 of it).
    ``SimConfig.process_noise_torque`` sets one variance for every joint
    instead.

    Induced covariance (the estimators' Q): to first order the held
    disturbance moves the state by :math:`G\,\delta\tau`, :math:`G =
    \partial f / \partial \tau` the discrete input Jacobian of the process
    model (exact through the integrator, from Pinocchio's ABA
    derivatives), so :math:`Q = G \Sigma_\tau G^T`, evaluated once at the
    run's initial state and torque (the gait moves G by a few per cent).
    """
    if config.process_noise_torque is not None:
        sigma = np.full(6, math.sqrt(config.process_noise_torque))
    else:
        inertia = np.diag(mass_matrix(model, model.createData(), x0[:6]))
        sigma = math.sqrt(config.rate_noise) * inertia / config.gait.dt
    if process is None:

        process = BipedProcess(model, dt=config.gait.dt)
    _, G = process.jacobian(x0, tau0)
    Q = (G * sigma**2) @ G.T
    return sigma, 0.5 * (Q + Q.T)


#: Estimators the lockstep loop runs as one batched filter for the whole batch
#: (:mod:`t2biped.estimation.batch`, batch-size invariant); the particle filters
#: stay one object per run (their draws come from per-run generators).
BATCHED_ESTIMATORS = tuple(name for name, kind in ESTIMATOR_KINDS.items() if kind.batched)


def _filter_covariances(config: SimConfig, Q_process: np.ndarray | None):
    """(Q, R, P0) the estimators assume."""
    q_diag, r_diag = _noise_covariances(config)
    if config.filter_process_noise is not None:
        Q = np.eye(12) * max(config.filter_process_noise, config.noise_floor)
    elif Q_process is None:
        Q = np.diag(np.maximum(q_diag, config.noise_floor))
    else:
        Q = Q_process + config.noise_floor * np.eye(12)
    R = np.diag(np.maximum(r_diag, config.noise_floor))
    P0 = np.eye(12) * config.initial_std**2
    return Q, R, P0


def _identity(X: np.ndarray) -> np.ndarray:
    return X


def make_estimator(config: SimConfig, process, x0: np.ndarray, rng_seed: np.random.SeedSequence,
                   Q_process: np.ndarray | None = None):
    """The configured single-run estimator on the biped process model, or None.

    ``Q_process``: the process-noise covariance the filter assumes (default
    diag of the configuration's w); the noise floor is added where needed.
    (:func:`simulate_many` builds the batched filters with
    :func:`make_batch_estimator` instead; this one serves the particle
    filters and other single-run users.) The filter is the registry's
    (``EstimatorKind.factory``).
    """
    kind = estimator_kind(config.estimator)
    if kind.factory is None:
        return None
    Q, R, P0 = _filter_covariances(config, Q_process)
    return resolve(kind.factory)(config, process, Q, R, x0, P0, int(rng_seed.generate_state(1)[0]))


def srukf(config: SimConfig, process, Q, R, x0, P0, seed: int):
    """The SRUKF (:class:`t2biped.estimation.SRUKF`) on the full-state measurement."""

    return SRUKF(process, _identity, Q, R, x0, P0)


def ukf(config: SimConfig, process, Q, R, x0, P0, seed: int):
    """The UKF (:class:`t2biped.estimation.UKF`)."""

    return UKF(process, _identity, Q, R, x0, P0)


def ekf(config: SimConfig, process, Q, R, x0, P0, seed: int):
    """The EKF (:class:`t2biped.estimation.EKF`) with the process model's exact state Jacobian."""

    return EKF(process, _identity, Q, R, x0, P0, F_jac=process.state_jacobian, H_jac=lambda x: np.eye(12))


def particle_filter(config: SimConfig, process, Q, R, x0, P0, seed: int, **proposal):
    """The bootstrap particle filter (``config.n_particles``), drawing from ``seed``."""

    return ParticleFilter(process, _identity, Q, R, x0, P0, n_particles=config.n_particles, seed=seed,
                          **proposal)


def optimal_particle_filter(config: SimConfig, process, Q, R, x0, P0, seed: int):
    """The particle filter with the optimal proposal of the linear measurement y = x + v."""
    return particle_filter(config, process, Q, R, x0, P0, seed, proposal="optimal", H=np.eye(12))


def _eye_jacobians(X: np.ndarray) -> np.ndarray:
    return np.repeat(np.eye(X.shape[1])[None], X.shape[0], axis=0)


def make_batch_estimator(config: SimConfig, process, x0: np.ndarray, n_runs: int,
                         Q_process: np.ndarray | None = None):
    """One batched estimator (:mod:`t2biped.estimation.batch`) for ``n_runs`` runs
    from the same ``x0``, or None if the configured estimator is not batched
    (``EstimatorKind.batch_factory``). Same Q, R, P0 as :func:`make_estimator`; run b's
    numbers are bit for bit those of the same filter at ``n_runs = 1``."""
    return make_run_batch_estimator([config] * int(n_runs), process, x0, [Q_process] * int(n_runs))


def make_run_batch_estimator(configs: Sequence[SimConfig], process, x0: np.ndarray,
                             Q_process: Sequence[np.ndarray | None]):
    """:func:`make_batch_estimator` for runs with a configuration each (the estimator the first's;
    they differ in their noise only, :func:`t2biped.loop.lockstep.shared_config`): each run's
    filter assumes its own Q and R, one (B, n, n) stack where they differ."""
    kind = estimator_kind(configs[0].estimator)
    if kind.batch_factory is None:
        return None
    covariances = [_filter_covariances(c, q) for c, q in zip(configs, Q_process)]
    Q, R, P0 = covariances[0]
    if any(not (np.array_equal(q, Q) and np.array_equal(r, R)) for q, r, _ in covariances[1:]):
        Q, R = np.stack([c[0] for c in covariances]), np.stack([c[1] for c in covariances])
    return resolve(kind.batch_factory)(process, Q, R, np.asarray(x0, dtype=float), P0, len(configs))


def batch_srukf(process, Q, R, x0, P0, n_runs: int):

    return BatchSRUKF(process, _identity, Q, R, x0, P0, n_runs=n_runs)


def batch_ukf(process, Q, R, x0, P0, n_runs: int):

    return BatchUKF(process, _identity, Q, R, x0, P0, n_runs=n_runs)


def batch_ekf(process, Q, R, x0, P0, n_runs: int):

    return BatchEKF(process, _identity, Q, R, x0, P0, F_jac=jacobian_per_run(process.state_jacobian),
                    H_jac=_eye_jacobians, n_runs=n_runs)


def make_flc(config: SimConfig):
    """The trunk compensator of the configuration (None for pid/ctc); built once
    per process for each (controller, preset, gait) and shared (it holds no state)."""
    if not config.uses_flc:
        return None
    stamp = None
    if is_preset_file(config.preset):

        stamp = os.stat(config.preset).st_mtime_ns  # a rewritten preset file is read again
    return _cached_flc(config.controller, config.preset, config.gait, stamp)


@functools.lru_cache(maxsize=32)
def _cached_flc(controller: str, preset: str, gait: GaitParams, stamp: int | None):
    config = SimConfig(controller=controller, preset=preset, gait=gait)
    return _build_flc(config)


def _build_flc(config: SimConfig):

    flc = resolve(controller_kind(config.controller).flc).from_preset(config.preset)
    if config.preset == "paper":
        g = config.gait
        frame_map = paper_frame_map((g.hip_start, g.hip_end), (g.swing_start, g.swing_end), load_preset("paper"))
    else:
        frame_map = FrameMap()
    return TrunkCompensator(flc, frame_map)


def make_plant(config: SimConfig, model: pin.Model, n_runs: int, seeds: Sequence[int] | None = None):
    """The configured true dynamics for a batch of ``n_runs`` runs (``seeds``
    draw each run's plant under model error): the registry's plant class,
    ``from_config``."""
    return resolve(plant_kind(config.plant).factory).from_config(config, model, n_runs, seeds)
