"""The closed loop of the paper's Figure 2, one single-support step, for a
batch of runs in lockstep.

Sample k (T = 0.025 s, k = 0 .. N-1), for every run of the batch at once:

1. measurement y(k) = x(k) + v(k)
2. estimator update with y(k) -> x^(k|k) (without an estimator the
   controllers read y(k) itself)
3. "predictable" trunk control: the estimator's prediction of the next
   sample from the newest estimate, x^-(k+1) = f(x^(k|k), tau(k-1)) (the
   torque still held; without an estimator, y(k)) -> hip and swing-ankle
   x by FK -> fuzzy controller -> trunk-centroid target -> IK box: the
   trunk lean about the planned hip of that sample
4. joint reference at k: the planned legs with that lean; joint controller
   (computed torque, eq. 33, or PID) on x^(k|k) -> tau(k)
5. plant (:mod:`t2biped.plants`): hold tau(k) (plus the torque disturbance
   under the ``torque`` reading) over T -> x(k+1), and the true joint
   acceleration at the start of the hold, from which the true ZMP and the
   margin of sample k; the believed ZMP from x^(k|k) and ABA at the belief,
   recorded apart
6. estimator time update with tau(k) -> a priori x^-(k+1|k) (row k+1 of
   ``x_prior``; without an estimator that row holds y(k))
7. under the ``state`` reading, w(k) is added to x(k+1)

This is DESIGN.md's data flow; the look-ahead in step 3 is a mean-only
evaluation of the estimator's process model, so the filter's own time
update (step 6) uses the torque actually applied.

Where the process noise enters (``SimConfig.process_noise_on``), the paper
being ambiguous:

* ``model`` (default; the paper's text on Figure 3, "the true trajectories
  here in the simulations are determined in advance"): the plant is
  deterministic, w exists only as the estimators' Q; v reaches the loop.
* ``state`` (the paper's x(k+1) = f(x(k), tau(k)) + w(k) read literally):
  w(k) is added to the true state after every hold.
* ``torque`` (a physical disturbance): a random joint torque held over each
  sample, so the state moves only as the dynamics let it; the estimators'
  Q is the covariance this induces over T (:func:`torque_noise`).

A tipping foot is a fall. The plant's ZMP is computed from the true state
and the plant's acceleration; wherever it leaves the sole the flat-foot
assumption of the welded plant fails, and on a contact plant the foot
rotates about its edge (measured in DESIGN.md). ``summarize`` reports
``tipped``, ``first_tip_sample`` and, on the rigid plant, ``fell`` = tipped
or a physical fall (a vertical ground reaction <= 0). A physical fall
stops the run cleanly; its record is kept up to and including the sample
whose hold ended in the fall.

Noise is drawn up front from the run's seed, so every configuration sees
the same w and v for the same seed (common random numbers), and the true
ZMP is never computed from anything but the true state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from .choices import CONTROLLERS, ESTIMATORS, FLC_CONTROLLERS, NOISE_READINGS, PLANTS, PRESETS, is_preset_file
from .control import PID, ComputedTorqueGains, PIDGains, computed_torque, feedforward_torques
from .errors import ParameterError, SimulationError
from .gait import GaitParams, plan_walk, set_trunk_pitch, trunk_reference
from .io import RunRecord
from .model import landmarks, mass_matrix, stance_model, total_com
from .params import BipedParams, reject_unknown_fields
from .zmp import ground_point, ground_wrench, margin

__all__ = ["SimConfig", "simulate", "simulate_many", "summarize", "run_metrics", "parse_noise",
           "torque_noise", "make_estimator", "make_batch_estimator", "make_flc", "believed_zmp", "flat_foot_zmp", "NOISE_LEVELS"]

#: Named noise levels (variance of every component of w and v).
NOISE_LEVELS = {"none": 0.0, "paper": 1e-3}


def parse_noise(value: str | float) -> float:
    """'none' -> 0, 'paper' -> 1e-3, or a non-negative variance."""
    if isinstance(value, str) and value in NOISE_LEVELS:
        return NOISE_LEVELS[value]
    try:
        variance = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"noise must be 'none', 'paper' or a variance >= 0, got {value!r}") from None
    if not math.isfinite(variance) or variance < 0:
        raise ParameterError(f"noise variance must be finite and >= 0, got {value!r}")
    return variance


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a run besides its seed (all SI units)."""

    controller: str = "t2flc"
    """'pid', 'ctc' (computed torque, trunk upright), 't1flc' or 't2flc'."""
    estimator: str = "srukf"
    """'none' (controllers read the noisy measurement), 'srukf', 'ukf', 'ekf', 'pf'
    (bootstrap particle filter) or 'pf-optimal' (optimal importance density
    for the linear measurement y = x + v)."""
    preset: str = "paper"
    """Fuzzy preset: 'paper' (Table 2, mapped by a FrameMap), 'calibrated', or
    the path of a preset file ending in .toml (a tuned one, in our frames)."""
    process_noise: float = 1e-3
    """Variance of w(k) on each joint angle (rad^2). Paper: 1e-3."""
    process_noise_rates: float | None = None
    """Variance of w(k) on each joint rate ((rad/s)^2); None = process_noise
    (the paper's w ~ N(0, 1e-3 I) on the whole state, read literally)."""
    process_noise_on: str = "model"
    """Where w enters: 'model' (only the estimators' Q; the plant is
    deterministic, as the paper's text on Figure 3 says), 'state' (added to
    the true state every sample, the paper's equation read literally) or
    'torque' (a random joint torque held over each sample; see
    :func:`torque_noise`)."""
    process_noise_torque: float | None = None
    """Under ``process_noise_on='torque'``: variance of the disturbance torque
    on every joint ((N m)^2). None (default): per joint
    sigma_j = sqrt(process_noise_rates) M_jj(q0) / T, the torque whose direct
    effect on the joint's rate over one sample, the other joints locked, has
    the paper's standard deviation (see :func:`torque_noise`)."""
    filter_process_noise: float | None = None
    """Variance the estimators assume for w on every state component (their
    Q's diagonal). None (default): the paper's, Q = the w it writes
    (process_noise, process_noise_rates); under the ``torque`` reading, the
    induced covariance. Under the ``model`` reading the plant has no process
    noise at all, so a filter matched to it would take Q ~ 0 (e.g. 1e-9):
    the paper leaves this open, so it is a parameter."""
    measurement_noise: float = 1e-3
    """Variance of v(k) on each state component. Paper: 1e-3."""
    plant: str = "rigid"
    """True dynamics: 'rigid' (the paper's: stance foot welded) or 'mujoco'
    (a contact simulation; :mod:`t2biped.plants.mujoco`)."""
    model_error: float = 0.0
    """Relative half-width e of the plant's model error (0 <= e < 1): every
    link's mass, inertia and CoM position of the *plant* scaled by a factor
    uniform in [1 - e, 1 + e], drawn from the run's seed
    (:func:`t2biped.uncertainty.plant_params_for_seed`); the controllers and
    estimators keep the nominal model (eq. 33's M^, C^, G^). 0: the nominal
    plant, bit for bit."""
    payload: float = 0.0
    """Extra mass carried at the plant's trunk CoM (kg, >= 0); unknown to the
    controllers and estimators."""
    impact_support: str = "auto"
    """Multi-step walks on the rigid plant: which points of the old stance
    foot may stay on the ground through the touch-down impact ('single':
    none, released; 'toe', 'heel', 'flat'; 'auto': the first of those that
    is consistent, :func:`t2biped.exchange.impact_map`)."""
    stop_at_tip: bool = False
    """End a run at its first tip (true ZMP off the sole) as at a physical
    fall, instead of simulating on with the welded foot. Off for Table 3
    (the paper's MZSM is over the whole step); on for walking experiments,
    where a tip ends the walk."""
    kp: float = ComputedTorqueGains.kp
    kv: float = ComputedTorqueGains.kv
    pid: PIDGains = field(default_factory=PIDGains)
    plant_substeps: int = 4
    """Integrator substeps per sample of the rigid plant (Dormand-Prince 5).
    Measured on states of closed-loop runs against DOP853
    (:mod:`t2biped.integration`, ``t2biped bench integrators``): DP5 x 3 is
    9.4e-9 rad per sample, x 4 2.6e-9, x 10 3.4e-11; the bar is 1e-8, and x 4
    keeps a 4x margin on it at 24 ABA calls per sample (x 10: 60). Table 3
    moves by < 1e-6 m between x 4 and x 10 (README)."""
    filter_substeps: int | None = None
    """Integrator substeps of the estimators' process model; None = the
    dynamics default (2 Dormand-Prince 5 steps)."""
    initial_std: float = 1e-3
    """S(0) = initial_std I (the paper's S(0) = diag(1e-3)), so P(0) = 1e-6 I."""
    noise_floor: float = 1e-9
    """Variance (> 0) given to the estimators' Q and R when a noise level
    is 0, so that their square roots exist."""
    n_particles: int = 200
    gait: GaitParams = field(default_factory=GaitParams)
    biped: BipedParams = field(default_factory=BipedParams)

    def __post_init__(self) -> None:
        from .exchange import SUPPORTS

        if isinstance(self.preset, str) and self.preset.endswith(".toml") and not is_preset_file(self.preset):
            raise ParameterError(f"SimConfig.preset: no preset file {self.preset!r}")
        preset_choices = (self.preset,) if is_preset_file(self.preset) else PRESETS
        for name, allowed in (("controller", CONTROLLERS), ("estimator", ESTIMATORS), ("preset", preset_choices),
                              ("process_noise_on", NOISE_READINGS), ("plant", PLANTS),
                              ("impact_support", SUPPORTS)):
            if getattr(self, name) not in allowed:
                raise ParameterError(f"SimConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        for name in ("process_noise", "measurement_noise", "initial_std", "noise_floor", "kp", "kv", "payload",
                     "model_error"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value >= 0):
                raise ParameterError(f"SimConfig.{name} must be a finite number >= 0, got {value!r}")
        if not self.model_error < 1:
            raise ParameterError(f"SimConfig.model_error must lie in [0, 1), got {self.model_error!r}")
        if self.plant == "mujoco" and (self.model_error or self.payload):
            raise ParameterError("SimConfig.model_error and payload need plant='rigid' (the MuJoCo plant "
                                 "builds one model for its batch; a perturbed MuJoCo plant is not built yet)")
        if not self.noise_floor > 0:
            raise ParameterError(f"SimConfig.noise_floor must be > 0, got {self.noise_floor!r}")
        for name in ("process_noise_rates", "process_noise_torque", "filter_process_noise"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, bool):
                    raise ParameterError(f"SimConfig.{name} must be a variance, got a bool")
                try:
                    object.__setattr__(self, name, parse_noise(value))
                except ParameterError as exc:
                    raise ParameterError(f"SimConfig.{name}: {exc}") from None
        for name in ("plant_substeps", "n_particles", "filter_substeps"):
            value = getattr(self, name)
            if name == "filter_substeps" and value is None:
                continue
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
                raise ParameterError(f"SimConfig.{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.stop_at_tip, bool):
            raise ParameterError(f"SimConfig.stop_at_tip must be a bool, got {self.stop_at_tip!r}")
        if self.n_particles < 2:
            raise ParameterError(f"SimConfig.n_particles must be >= 2 (a particle filter needs at least "
                                 f"two particles to resample), got {self.n_particles}")
        for name, cls in (("pid", PIDGains), ("gait", GaitParams), ("biped", BipedParams)):
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"SimConfig.{name} must be a {cls.__name__}, "
                                     f"got {type(getattr(self, name)).__name__}")

    @property
    def uses_flc(self) -> bool:
        return self.controller in FLC_CONTROLLERS

    @property
    def rate_noise(self) -> float:
        """Variance of w on each joint rate ((rad/s)^2)."""
        return self.process_noise if self.process_noise_rates is None else self.process_noise_rates

    @property
    def deterministic(self) -> bool:
        """No random input reaches this configuration's runs (every seed gives the same record)."""
        plant_noise = self.process_noise_on != "model" and (self.process_noise > 0 or self.rate_noise > 0
                                                             or bool(self.process_noise_torque))
        random_filter = self.estimator in ("pf", "pf-optimal")
        return not plant_noise and self.measurement_noise == 0 and not random_filter and self.model_error == 0

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["pid"] = asdict(self.pid)
        out["gait"] = asdict(self.gait)
        out["biped"] = self.biped.to_dict()
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "SimConfig":
        reject_unknown_fields(cls, values)
        kwargs = dict(values)
        if isinstance(kwargs.get("pid"), dict):
            reject_unknown_fields(PIDGains, kwargs["pid"])
            kwargs["pid"] = PIDGains(**kwargs["pid"])
        if isinstance(kwargs.get("gait"), dict):
            kwargs["gait"] = GaitParams.from_dict(kwargs["gait"])
        if isinstance(kwargs.get("biped"), dict):
            kwargs["biped"] = BipedParams.from_dict(kwargs["biped"])
        return cls(**kwargs)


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
        from .dynamics import BipedProcess

        process = BipedProcess(model, dt=config.gait.dt)
    _, G = process.jacobian(x0, tau0)
    Q = (G * sigma**2) @ G.T
    return sigma, 0.5 * (Q + Q.T)


#: Estimators the lockstep loop runs as one batched filter for the whole batch
#: (:mod:`t2biped.estimation.batch`, batch-size invariant); the particle filters
#: stay one object per run (their draws come from per-run generators).
BATCHED_ESTIMATORS = ("srukf", "ukf", "ekf")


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
    (:func:`simulate_many` builds the SRUKF, UKF and EKF with
    :func:`make_batch_estimator` instead; this one serves the particle
    filters and other single-run users.)
    """
    from . import estimation

    if config.estimator == "none":
        return None
    Q, R, P0 = _filter_covariances(config, Q_process)
    h = _identity
    if config.estimator == "srukf":
        return estimation.SRUKF(process, h, Q, R, x0, P0)
    if config.estimator == "ukf":
        return estimation.UKF(process, h, Q, R, x0, P0)
    if config.estimator == "ekf":
        return estimation.EKF(process, h, Q, R, x0, P0, F_jac=process.state_jacobian, H_jac=lambda x: np.eye(12))
    proposal = {"proposal": "optimal", "H": np.eye(12)} if config.estimator == "pf-optimal" else {}
    return estimation.ParticleFilter(process, h, Q, R, x0, P0, n_particles=config.n_particles,
                                     seed=int(rng_seed.generate_state(1)[0]), **proposal)


def _eye_jacobians(X: np.ndarray) -> np.ndarray:
    return np.repeat(np.eye(X.shape[1])[None], X.shape[0], axis=0)


def make_batch_estimator(config: SimConfig, process, x0: np.ndarray, n_runs: int,
                         Q_process: np.ndarray | None = None):
    """One batched estimator (:mod:`t2biped.estimation.batch`) for ``n_runs`` runs
    from the same ``x0``, or None if the configured estimator is not batched
    (``BATCHED_ESTIMATORS``). Same Q, R, P0 as :func:`make_estimator`; run b's
    numbers are bit for bit those of the same filter at ``n_runs = 1``."""
    from .estimation.batch import BatchEKF, BatchSRUKF, BatchUKF, jacobian_per_run

    if config.estimator not in BATCHED_ESTIMATORS:
        return None
    Q, R, P0 = _filter_covariances(config, Q_process)
    x0 = np.asarray(x0, dtype=float)
    if config.estimator == "srukf":
        return BatchSRUKF(process, _identity, Q, R, x0, P0, n_runs=n_runs)
    if config.estimator == "ukf":
        return BatchUKF(process, _identity, Q, R, x0, P0, n_runs=n_runs)
    return BatchEKF(process, _identity, Q, R, x0, P0, F_jac=jacobian_per_run(process.state_jacobian),
                    H_jac=_eye_jacobians, n_runs=n_runs)


def make_flc(config: SimConfig):
    """The trunk compensator of the configuration (None for pid/ctc); built once
    per process for each (controller, preset, gait) and shared (it holds no state)."""
    if not config.uses_flc:
        return None
    stamp = None
    if is_preset_file(config.preset):
        import os

        stamp = os.stat(config.preset).st_mtime_ns  # a rewritten preset file is read again
    return _cached_flc(config.controller, config.preset, config.gait, stamp)


@functools.lru_cache(maxsize=32)
def _cached_flc(controller: str, preset: str, gait: GaitParams, stamp: int | None):
    config = SimConfig(controller=controller, preset=preset, gait=gait)
    return _build_flc(config)


def _build_flc(config: SimConfig):
    from .fuzzy import T1FLC, T2FLC, load_preset
    from .trunk import FrameMap, TrunkCompensator, paper_frame_map

    cls = T2FLC if config.controller == "t2flc" else T1FLC
    flc = cls.from_preset(config.preset)
    if config.preset == "paper":
        g = config.gait
        frame_map = paper_frame_map((g.hip_start, g.hip_end), (g.swing_start, g.swing_end), load_preset("paper"))
    else:
        frame_map = FrameMap()
    return TrunkCompensator(flc, frame_map)


def make_plant(config: SimConfig, model: pin.Model, n_runs: int, seeds: Sequence[int] | None = None):
    """The configured true dynamics for a batch of ``n_runs`` runs (``seeds``
    draw each run's plant under model error)."""
    if config.plant == "mujoco":
        from .plants.mujoco import MujocoPlant

        return MujocoPlant(config.biped, dt=config.gait.dt, n_runs=n_runs)
    from .plants import RigidPlant

    run_params = None
    if config.model_error or config.payload:
        from .uncertainty import plant_params_for_seed

        seeds = range(n_runs) if seeds is None else seeds
        run_params = [plant_params_for_seed(config.biped, config.model_error, config.payload, int(s))
                      for s in seeds]
    return RigidPlant(model, dt=config.gait.dt, n_runs=n_runs, substeps=config.plant_substeps,
                      params=config.biped, support=config.impact_support, run_params=run_params)


def flat_foot_zmp(model: pin.Model, data: pin.Data, state: np.ndarray,
                  acceleration: np.ndarray) -> tuple[np.ndarray, bool]:
    """ZMP (m) of the welded model at ``state`` = [q, qd] with joint accelerations.

    Where the vertical ground reaction is <= 0 no ZMP exists: the CoM's
    ground projection is returned with ``False`` (never a NaN).
    """
    q, v = state[:6], state[6:]
    point = ground_point(*ground_wrench(model, data, q, v, acceleration))
    if point is not None:
        return point, True
    return total_com(model, data, q)[1][:2], False


def believed_zmp(model: pin.Model, data: pin.Data, belief: np.ndarray,
                 acceleration: np.ndarray) -> tuple[np.ndarray, bool]:
    """ZMP the controller believes in, from its state estimate (m): the
    :func:`flat_foot_zmp` of the belief; where a noisy belief implies no
    ground contact the record holds the believed CoM's ground projection and
    ``zmp_believed_valid`` is False for that sample."""
    return flat_foot_zmp(model, data, belief, acceleration)


class _Diverged(Exception):
    """One run's estimator or plant diverged (carried to that run's result)."""


class _Run:
    """Per-run state the lockstep loop keeps besides the batched arrays."""

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self.error: SimulationError | None = None
        self.estimator = None
        self.pid = None
        self.n_samples = 0
        self.physical_fall = False
        self.tip_stop = False
        self.fall_time = -1.0
        self.energy_lost: list[float] = []
        self.qd_jump: list[list[float]] = []
        self.landing: list[list[float]] = []


def _check_seed(seed: Any) -> int:
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _estimator_call(step, argument, k: int, what: str) -> None:
    """Run an estimator step; its numerical failure (NaN from a diverged
    filter) is a failed simulation, not a user's mistake."""
    try:
        step(argument)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise _Diverged(f"sample {k}: the estimator diverged in {what}: {exc}") from exc


def _batch_call(call, mask: np.ndarray, fail) -> np.ndarray:
    """``call(sel)`` on the batched estimator for the runs of ``mask``; returns the
    runs it committed. A :class:`~t2biped.estimation.batch.BatchStepError`
    commits nothing and names its runs: those fail (``fail(b, exc)``) and the
    step is repeated for the others, which get the numbers they would get
    alone (the batched filters are batch-size invariant). Any other numerical
    error is resolved one run at a time."""
    from .estimation.batch import BatchStepError

    sel = mask.copy()
    while sel.any():
        try:
            call(sel.copy())
            return sel
        except BatchStepError as exc:
            runs = [int(b) for b in exc.runs if sel[b]]
            if not runs:
                break
            for b in runs:
                fail(b, exc)
                sel[b] = False
        except (ValueError, np.linalg.LinAlgError):
            break
    if not sel.any():
        return sel
    ok = np.zeros_like(sel)
    for b in np.flatnonzero(sel):   # the fallback: each run alone
        one = np.zeros_like(sel)
        one[b] = True
        try:
            call(one)
            ok[b] = True
        except (ValueError, np.linalg.LinAlgError) as exc:
            fail(b, exc)
    return ok


@functools.lru_cache(maxsize=16)
def _setup(params: BipedParams, gait: GaitParams):
    """The stance model and the walk plan, built once per process per (robot, gait).

    Shared read-only: the loop and its plants make their own ``Data``; the
    plan's arrays are only read.
    """
    return stance_model(params), plan_walk(gait, params)


def simulate_many(config: SimConfig | None = None, seeds: Sequence[int] = (0,), *, compensator=None,
                  errors: str = "raise") -> list:
    """Run the Figure 2 loop for every seed, in lockstep; one record per seed, in order.

    All runs share one plant call per sample (``B`` = number of seeds). A
    run that falls physically stops at the fall (its record ends there);
    a run whose estimator or plant diverges numerically fails with a
    :class:`~t2biped.errors.SimulationError`: raised (``errors="raise"``,
    the first one) or put in that run's place in the list
    (``errors="return"``). ``compensator`` (a callable (x_hip, x_ankle) ->
    trunk-centroid x, m) replaces the configured fuzzy controller, e.g. a
    preset being fitted.
    """
    from .dynamics import BipedProcess

    config = SimConfig() if config is None else config
    if errors not in ("raise", "return"):
        raise ParameterError(f"errors must be 'raise' or 'return', got {errors!r}")
    seeds = [_check_seed(s) for s in seeds]
    if not seeds:
        raise ParameterError("simulate_many needs at least one seed")
    if compensator is not None and not config.uses_flc:
        raise ParameterError(f"a compensator needs a fuzzy controller configuration (t1flc/t2flc), "
                             f"got controller={config.controller!r}")
    B = len(seeds)
    p = config.biped
    model, plan = _setup(p, config.gait)
    data = model.createData()
    n_samples = plan.t.shape[0]
    exchanges = set(int(k) for k in plan.exchanges)  # samples that start a new step
    dt = config.gait.dt
    filter_kwargs = {} if config.filter_substeps is None else {"substeps": config.filter_substeps}
    process = BipedProcess(model, dt=dt, **filter_kwargs)
    plant = make_plant(config, model, B, seeds)
    reading = config.process_noise_on

    flc = make_flc(config) if compensator is None else compensator
    max_lean = config.gait.max_lean
    lean0 = 0.0
    if flc is not None:
        # The step starts from the pose the trunk controller held at the end
        # of the previous step, not upright: otherwise its first command
        # would be a jump of the trunk reference.
        lean0 = float(trunk_reference(flc(plan.hip[0, 0], plan.swing_ankle[0, 0]), plan.hip[0, 0], p,
                                      max_lean=max_lean))
    x0 = np.concatenate([set_trunk_pitch(plan.q[0], lean0), plan.qd[0]])
    tau_ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    gains = ComputedTorqueGains(config.kp, config.kv)
    marks0 = landmarks(model, data, plan.q[0])
    heel, toe = marks0["heel"][0], marks0["toe"][0]

    q_diag, r_diag = _noise_covariances(config)
    Q_process = None
    tau_sigma = np.zeros(6)
    if reading == "torque":
        tau_sigma, Q_process = torque_noise(config, model, x0, tau_ff[0], process)

    runs = [_Run(s) for s in seeds]
    W = np.zeros((B, n_samples, 12))
    V = np.zeros((B, n_samples, 12))
    for b, run in enumerate(runs):
        noise_seq, filter_seq = np.random.SeedSequence(run.seed).spawn(2)
        noise_rng = np.random.default_rng(noise_seq)
        # Same draws under every reading (common random numbers): the
        # state reading scales them by sqrt(Q), the torque reading drives
        # the disturbance torque with the rate half.
        W[b] = noise_rng.standard_normal((n_samples, 12))
        V[b] = noise_rng.standard_normal((n_samples, 12)) * np.sqrt(r_diag)
        if config.estimator not in BATCHED_ESTIMATORS:
            run.estimator = make_estimator(config, process, x0.copy(), filter_seq, Q_process)
        if config.controller == "pid":
            run.pid = PID.from_model(model, plan.q[0], dt, config.pid)
    w_state = W * np.sqrt(q_diag) if reading == "state" else np.zeros_like(W)
    tau_dist = W[:, :, 6:] * tau_sigma if reading == "torque" else np.zeros((B, n_samples, 6))
    uses_estimator = config.estimator != "none"
    # SRUKF, UKF, EKF: one batched filter for the batch (batch-size invariant:
    # run b's numbers do not depend on B nor on b's place), masked to the
    # active runs; the particle filters: one filter per run.
    batch_est = make_batch_estimator(config, process, x0.copy(), B, Q_process) \
        if config.estimator in BATCHED_ESTIMATORS else None

    def rows(width: int | tuple[int, ...] = (), dtype=float, fill=0.0) -> np.ndarray:
        shape = (B, n_samples) + ((width,) if isinstance(width, int) else tuple(width))
        return np.full(shape, fill, dtype=dtype)

    rec = {name: rows(width) for name, width in (
        ("x_true", 12), ("y_meas", 12), ("x_est", 12), ("x_prior", 12), ("x_ref", 12), ("qdd_ref", 6),
        ("tau", 6), ("a_true", 6), ("zmp_true", 2), ("zmp_believed", 2), ("x_lookahead", 12),
        ("cop", 2), ("ground_force", 3), ("foot_pose", 3), ("swing_clearance", ()), ("stance_ankle_x", ()))}
    rec["heel_contact"] = rows(dtype=bool, fill=False)
    rec["toe_contact"] = rows(dtype=bool, fill=False)
    rec["zmp_believed_valid"] = rows(dtype=bool, fill=True)
    lean = rows()
    trunk_target = np.repeat(plan.hip[None, :, 0], B, axis=0)  # upright: trunk CoM over the hip
    flc_inputs = np.repeat(np.stack([plan.hip[:, 0], plan.swing_ankle[:, 0]], axis=1)[None], B, axis=0)

    plant.reset(np.repeat(x0[None], B, axis=0))
    stance_x = np.zeros(B)
    x_prior = np.repeat(x0[None], B, axis=0)
    tau_prev = np.repeat(tau_ff[:1], B, axis=0)  # the torque that was holding the initial pose
    active = np.ones(B, dtype=bool)

    def fail(b: int, message: str) -> None:
        runs[b].error = SimulationError(message)
        active[b] = False

    from .exchange import exchange_jacobian, impact_map

    def impact(x: np.ndarray) -> np.ndarray:
        """The support exchange on a state (impact, then the mirror map)."""
        return impact_map(x, p, config.impact_support).x_post

    def exchange_runs(k: int) -> None:
        """Touch-down after the hold of sample k: plant, estimators, PID, records."""
        ex = plant.exchange(active)
        for b in np.flatnonzero(active):
            run = runs[b]
            # NaN (a contact plant: the contacts did the impact) is stored as None in JSON
            run.energy_lost.append(None if np.isnan(ex.energy_lost[b]) else float(ex.energy_lost[b]))
            run.qd_jump.append(None if np.isnan(ex.qd_jump[b]).any() else [float(v) for v in ex.qd_jump[b]])
            run.landing.append([float(ex.landing_height[b]), float(ex.landing_pitch[b])])
            stance_x[b] = ex.stance_x[b]
            if run.pid is not None:
                run.pid.reset()  # the integral's joints change roles with the legs
            if batch_est is not None:
                continue
            est = run.estimator
            if est is None:
                x_prior[b] = impact(x_prior[b])
                continue
            try:
                J = exchange_jacobian(np.asarray(est.x, dtype=float), p, config.impact_support)
                est.relabel(impact, J)
            except (ValueError, np.linalg.LinAlgError) as exc:
                fail(b, f"sample {k + 1}: the estimator diverged at the support exchange: {exc}")
                continue
            x_prior[b] = np.asarray(est.x_prior, dtype=float)
        if batch_est is not None:
            relabel_batch(k)

    def relabel_batch(k: int) -> None:
        """The batched filter across the exchange: per active run, mean through the
        impact map, covariance by its Jacobian at the run's estimate."""
        mask = active.copy()
        xs = np.asarray(batch_est.x, dtype=float)
        Js: list = [None] * B
        for b in np.flatnonzero(mask):
            try:
                Js[b] = exchange_jacobian(xs[b].copy(), p, config.impact_support)
            except (ValueError, np.linalg.LinAlgError) as exc:
                fail(b, f"sample {k + 1}: the estimator diverged at the support exchange: {exc}")
                mask[b] = False

        def relabel(sel: np.ndarray) -> None:
            batch_est.relabel(impact, Js, sel)

        done = _batch_call(relabel, mask, lambda b, exc: fail(
            b, f"sample {k + 1}: the estimator diverged at the support exchange: {exc}"))
        x_prior[done] = np.asarray(batch_est.x_prior, dtype=float)[done]

    def step_estimators(method: str, argument: np.ndarray, out: np.ndarray, readout: str, k: int) -> None:
        """Each active run's estimator ``method(argument[b])``, its ``readout`` into ``out[b]``;
        a run whose estimator diverges fails alone."""
        if batch_est is not None:
            def call(sel: np.ndarray) -> None:
                batch_est.active = sel
                getattr(batch_est, method)(argument)

            done = _batch_call(call, active.copy(), lambda b, exc: fail(
                b, f"sample {k}: the estimator diverged in {method}: {exc}"))
            out[done] = np.asarray(getattr(batch_est, readout), dtype=float)[done]
            return
        for b in np.flatnonzero(active):
            est = runs[b].estimator
            if est is None:
                continue
            try:
                _estimator_call(getattr(est, method), argument[b], k, method)
            except _Diverged as exc:
                fail(b, str(exc))
                continue
            out[b] = np.asarray(getattr(est, readout), dtype=float)

    for k in range(n_samples):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        X = plant.x
        Y = X + V[:, k]
        rec["x_true"][idx, k] = X[idx]
        rec["stance_ankle_x"][idx, k] = stance_x[idx]
        rec["y_meas"][idx, k] = Y[idx]
        rec["x_prior"][idx, k] = x_prior[idx]
        belief = Y.copy()
        step_estimators("update", Y, belief, "x", k)
        idx = np.flatnonzero(active)
        rec["x_est"][idx, k] = belief[idx]

        # Predictable trunk control: the fuzzy controller reads the
        # estimator's prediction of the next sample, made from the newest
        # estimate with the torque still held; without an estimator it reads
        # the measurement. The IK box leans the trunk about the planned hip
        # of the sample the target is for (k+1, or k): about the hip it
        # read instead, the hip's estimation error would enter the lean
        # undamped (measured: 2-5 cm less margin under the paper's noise).
        if uses_estimator and idx.size:
            source = belief.copy()
            source[idx] = process(belief[idx], tau_prev[idx])
            if k + 1 in exchanges:  # the sample predicted starts a new step: predict across the exchange
                for b in idx:
                    if np.all(np.isfinite(source[b])):
                        source[b] = impact(source[b])
            for b in idx:
                if not np.all(np.isfinite(source[b])):
                    fail(b, f"sample {k}: the estimator's prediction diverged (NaN or inf)")
            idx = np.flatnonzero(active)
            target_sample = min(k + 1, n_samples - 1)
        else:
            source, target_sample = Y, k
        rec["x_lookahead"][idx, k] = source[idx]
        if flc is not None and idx.size:
            for b in idx:
                marks = landmarks(model, data, source[b, :6])
                flc_inputs[b, k] = (marks["hip"][0], marks["swing_ankle"][0])
                # One scalar inference per run (~12 us), not one batched call:
                # the batched path's matrix products round differently with
                # the batch size (1e-17), and the closed loop would carry that
                # into a run's numbers; this way a run is the same alone and
                # in any batch.
                trunk_target[b, k] = float(flc(flc_inputs[b, k, 0], flc_inputs[b, k, 1]))
            lean[idx, k] = trunk_reference(trunk_target[idx, k], plan.hip[target_sample, 0], p, max_lean=max_lean)

        q_ref = set_trunk_pitch(np.repeat(plan.q[k][None], B, axis=0), lean[:, k])
        rec["x_ref"][idx, k, :6], rec["x_ref"][idx, k, 6:] = q_ref[idx], plan.qd[k]
        rec["qdd_ref"][idx, k] = plan.qdd[k]
        tau = np.zeros((B, 6))
        for b in idx:
            if runs[b].pid is not None:
                ff = tau_ff[k] if config.pid.feedforward else 0.0
                tau[b] = runs[b].pid(belief[b, :6], belief[b, 6:], q_ref[b], plan.qd[k], ff)
            else:
                tau[b] = computed_torque(model, data, belief[b, :6], belief[b, 6:], q_ref[b], plan.qd[k],
                                         plan.qdd[k], gains)
        rec["tau"][idx, k] = tau[idx]
        tau_prev = tau

        step = plant.step(tau + tau_dist[:, k], active)
        for name, value in (("a_true", step.acceleration), ("cop", step.cop),
                            ("ground_force", step.ground_force), ("foot_pose", step.foot_pose),
                            ("heel_contact", step.heel_contact), ("toe_contact", step.toe_contact)):
            rec[name][idx, k] = value[idx]
        for b in idx:
            x = X[b]
            marks = landmarks(model, data, x[:6])
            rec["swing_clearance"][b, k] = min(marks["swing_heel"][2], marks["swing_toe"][2])
            if step.zmp is not None and np.all(np.isfinite(step.zmp[b])):
                rec["zmp_true"][b, k] = step.zmp[b]  # the plant's own model (the true one under model error)
            else:  # computed here; where the foot is pulled off the ground, the CoM projection
                rec["zmp_true"][b, k] = flat_foot_zmp(model, data, x, step.acceleration[b])[0]
            a_believed = pin.aba(model, data, belief[b, :6], belief[b, 6:], tau[b])
            rec["zmp_believed"][b, k], rec["zmp_believed_valid"][b, k] = believed_zmp(
                model, data, belief[b], a_believed)
            runs[b].n_samples = k + 1
            if step.fallen[b]:
                runs[b].physical_fall = True
                runs[b].fall_time = float(plan.t[k] + step.fall_offset[b])
                active[b] = False
            elif config.stop_at_tip and config.plant == "rigid" and margin(rec["zmp_true"][b, k, 0], heel, toe) < 0:
                runs[b].tip_stop = True
                active[b] = False
        idx = np.flatnonzero(active)
        if k + 1 == n_samples:
            break
        if uses_estimator:
            step_estimators("predict", tau, x_prior, "x_prior", k)
        else:
            x_prior[idx] = Y[idx]  # no estimator: the last measurement is all it knows
        idx = np.flatnonzero(active)
        if reading == "state":
            plant.kick(np.where(active[:, None], w_state[:, k], 0.0))
        if k + 1 in exchanges and idx.size:
            exchange_runs(k)
        X_next = plant.x
        for b in idx:
            if not np.all(np.isfinite(X_next[b])):
                fail(b, f"sample {k + 1}: the plant state diverged (NaN or inf)")

    out: list = []
    for b, run in enumerate(runs):
        if run.error is not None:
            if errors == "raise":
                raise run.error
            out.append(run.error)
            continue
        n = run.n_samples
        arrays = {name: value[b, :n].copy() for name, value in rec.items()}
        x_margin = margin(arrays["zmp_true"][:, 0], heel, toe)
        arrays.update(t=plan.t[:n].copy(), margin=x_margin,
                      margin_believed=margin(arrays["zmp_believed"][:, 0], heel, toe),
                      trunk_target=trunk_target[b, :n].copy(), lean_ref=lean[b, :n].copy(),
                      flc_inputs=flc_inputs[b, :n].copy(), w_state=w_state[b, :n].copy(),
                      tau_disturbance=tau_dist[b, :n].copy(), foot_pitch=arrays["foot_pose"][:, 2].copy(),
                      step_index=plan.step_index[:n].copy())
        meta = {"heel_x": float(heel), "toe_x": float(toe), "dt": dt,
                "estimator_recoveries": (int(batch_est.n_recoveries[b]) if batch_est is not None
                                         else int(getattr(run.estimator, "n_recoveries", 0) or 0)),
                "plant": config.plant, "process_noise_on": reading,
                "physical_fall": bool(run.physical_fall), "physical_fall_time": float(run.fall_time),
                "stopped_at_tip": bool(run.tip_stop), "steps": int(config.gait.steps),
                "touchdown_samples": sorted(k for k in exchanges if k < n),
                "impact_energy_loss": run.energy_lost, "impact_velocity_jump": run.qd_jump,
                "touchdown_landing": run.landing,
                "planned_samples": int(n_samples), "torque_noise_std": tau_sigma.tolist()}
        meta.update(run_metrics(arrays, heel, toe, meta))
        out.append(RunRecord(arrays=arrays, config=config.to_dict(), seed=run.seed, meta=meta))
    return out


def simulate(config: SimConfig | None = None, seed: int = 0, *, compensator=None) -> RunRecord:
    """Run one step of the Figure 2 loop; returns the full record (no disk I/O).

    The one-run case of :func:`simulate_many`: ``simulate(c, s)`` equals
    ``simulate_many(c, [s])[0]``. A numerical divergence raises
    :class:`~t2biped.errors.SimulationError`; a fall does not (see
    ``summarize(record)["fell"]``).
    """
    return simulate_many(config, [_check_seed(seed)], compensator=compensator)[0]


def run_metrics(arrays, heel: float, toe: float, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """Margins from the true ZMP, tipping, falls and the estimation error of one run.

    MZSM (eq. 34) is the mean margin over the samples run (the paper's,
    so it stays comparable; a tipping run is not left out). ``tipped``: the
    true ZMP left the sole at some sample, i.e. the flat-foot assumption
    failed there (a tipping foot); ``first_tip_sample`` is the first such
    sample (-1 if none). ``fell``: on the rigid plant, tipped or a
    physical fall (vertical reaction <= 0); on a contact plant, the
    plant's own fall criterion. ``fall_time`` (s, -1 if none).
    ``steps_walked``: whole steps completed before the fall (all of them
    for a walk that does not fall); ``mzsm_per_step`` the MZSM of each step
    run; ``impact_energy_loss`` (J) one entry per touch-down.

    MSE: the paper's (1/Nr) sum_r sum_k [x(k) - x^_r(k)]^2 is read per
    sample, (1/N) sum_k, since its Figure 4 values (~4e-4 rad^2) are below
    the 1e-3 measurement variance; ``mse_per_joint`` is that for each joint
    angle and ``mse`` their mean over the six joints.
    """
    meta = {} if meta is None else meta
    m = margin(arrays["zmp_true"][:, 0], heel, toe)
    err2 = (arrays["x_true"][:, :6] - arrays["x_est"][:, :6]) ** 2
    per_joint = err2.mean(axis=0)
    outside = np.flatnonzero(m < 0)
    tipped = bool(outside.size)
    first_tip = int(outside[0]) if tipped else -1
    physical = bool(meta.get("physical_fall", False))
    t = np.asarray(arrays["t"])
    if meta.get("plant", "rigid") == "rigid":
        fell = tipped or physical
        fall_time = float(t[first_tip]) if tipped else float(meta.get("physical_fall_time", -1.0))
    else:
        fell = physical
        fall_time = float(meta.get("physical_fall_time", -1.0)) if physical else -1.0
    step_index = np.asarray(arrays["step_index"]) if "step_index" in arrays else np.zeros(len(t), dtype=int)
    steps = int(meta.get("steps", 1))
    if fell:
        fall_sample = first_tip if (tipped and meta.get("plant", "rigid") == "rigid") else len(t) - 1
        steps_walked = int(step_index[fall_sample]) if len(t) else 0
    else:
        steps_walked = steps if meta.get("planned_samples", len(t)) == len(t) else int(step_index[-1])
    per_step = [float(m[step_index == s].mean()) for s in range(int(step_index.max()) + 1)] if len(t) else []
    clearance = arrays["swing_clearance"] if "swing_clearance" in arrays else np.array([np.nan])
    pitch = arrays["foot_pitch"] if "foot_pitch" in arrays else np.zeros(1)
    return {"mzsm": float(m.mean()), "min_margin": float(m.min()),
            "samples_outside": int(outside.size), "tipped": tipped, "first_tip_sample": first_tip,
            "min_swing_clearance": float(np.min(clearance)), "fell": bool(fell), "fall_time": fall_time,
            "physical_fall": physical, "max_foot_pitch": float(np.max(np.abs(pitch))),
            "completed": int(len(t)) == int(meta.get("planned_samples", len(t))),
            "steps_walked": steps_walked, "mzsm_per_step": per_step,
            "impact_energy_loss": [e for e in meta.get("impact_energy_loss", []) if e is not None],
            "mse": float(per_joint.mean()), "mse_per_joint": per_joint.tolist()}


def summarize(record: RunRecord) -> dict[str, Any]:
    """The numbers a user looks at first, recomputed from the record's arrays."""
    return run_metrics(record, record.meta["heel_x"], record.meta["toe_x"], record.meta)
