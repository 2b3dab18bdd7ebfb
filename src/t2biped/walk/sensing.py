r"""What the walk's controller sees: joint encoders with the paper's noise, a trunk IMU, and the estimators.

The preview walk (:mod:`t2biped.walk.loop`) feeds its whole-body
controller the nine walker coordinates (stance-sole base x, z, pitch and
the six joints). Under noise the controller does not see them: it sees

* the six joint angles and rates with the paper's v ~ N(0, sigma_v^2 I)
  (``SimConfig.measurement_noise`` is sigma_v^2; paper 1e-3);
* a trunk IMU: the trunk's absolute pitch and its pitch rate (gyro), each
  with its own noise std (:class:`WalkSensing`, ``imu_pitch_std``,
  ``imu_gyro_std``; defaults 5e-3 rad and 5e-3 rad/s, see docs/walking.md);

and rebuilds the base from the stance leg's kinematics: the base pitch
(the stance sole's) is the trunk pitch less the three stance-leg joints
(the trunk's pitch is the base pitch plus stance ankle, knee and hip, in
these coordinates), and the base x, z put the stance ankle at its planned
place on the floor (the plan's foothold, ``ankle_height`` above it): the
gait is tracked in the stance foot's frame, as a robot with no global
position sensor does. No flat-foot assumption is made: a tilted foot shows
as a base pitch (through the IMU), and the sole point swings about the
ankle with it.

The *channels* of the estimators: seven angles (the six joints, then the
trunk pitch) and their seven rates, ``x = [theta (7), omega (7)]`` (14).
The measurement is ``y = x + v`` with ``R = diag(sigma_v^2 (6), sigma_p^2,
sigma_v^2 (6), sigma_g^2)``. The process model of every channel is a double
integrator driven by the commanded acceleration held over the sample
(the whole-body controller's projected acceleration, :attr:`WholeBodyController.last_acceleration`):

.. math:: \theta_{k+1} = \theta_k + T \omega_k + \tfrac{T^2}{2} a_k + \tfrac{T^2}{2} e_k,\quad
          \omega_{k+1} = \omega_k + T a_k + T e_k,

with an unmodelled acceleration of std sigma_a over a sample per channel
(``filter_accel_std``), taken as continuous white noise of spectral density
sigma_a^2 T: ``Q = sigma_a^2 [[T^4/3, T^3/2], [T^3/2, T^2]]`` per channel
(full rank; the piecewise-constant ``sigma_a^2 G G^T``, ``G = [T^2/2, T]``,
is rank 1 and ties each angle increment to its rate increment exactly,
which the walk's truth does not obey: its NEES stayed at 25 for dimension
14 however large sigma_a). sigma_a may be one number or one per channel
(:attr:`WalkSensing.channel_accel_std`: the walk's unmodelled acceleration
differs by an order of magnitude between the stance leg, the swing leg and
the trunk), per hold class (single / double support); or Q is fixed at
``filter_q`` I_14 (the paper's Q read per channel). :class:`JointKF` is
this model's Kalman filter (block-diagonal, so one 2-state filter per
channel, the DESIGN.md prototype); :class:`WalkFilter` runs the project's
SRUKF, UKF, EKF or particle filter (:mod:`t2biped.estimation`, public API)
on the same model (the Gaussian ones reduce to the same filter on a linear
model, to rounding). At the
exchange the channels are relabelled by the plant's mirror map (joints
``q+_i = -q-_(5-i)``, the trunk pitch is absolute and stays).

Randomness: one :class:`numpy.random.Generator` per run, from the run's seed;
one draw of 14 normals per sample, in channel order.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..estimation.ekf import EKF
from ..estimation.pf import ParticleFilter
from ..estimation.srukf import SRUKF
from ..estimation.ukf import UKF
from ..loop.registry import ESTIMATOR_KINDS, estimator_kind, resolve
from ..robot.params import reject_unknown_fields

__all__ = ["WalkSensing", "WalkSensors", "RawFeedback", "JointKF", "WalkSRUKF", "WalkFilter", "PF_PARTICLES", "WALK_ESTIMATORS",
           "channels_of_walker", "walker_of_channels", "mirror_channels", "channel_accel", "make_walk_estimator",
           "nees", "nis", "nees_band", "N_CHANNELS"]

#: Angles per state: the six joints and the trunk pitch.
N_CHANNELS = 7
#: Estimators of the preview walk: the entries of :data:`t2biped.loop.registry.ESTIMATOR_KINDS` marked ``walk``.
WALK_ESTIMATORS = tuple(k.name for k in ESTIMATOR_KINDS.values() if k.walk)


@dataclass(frozen=True)
class WalkSensing:
    """The walk's sensors beyond the joint encoders, and its filters' process noise (SI units)."""

    imu_pitch_std: float = 5e-3
    """Trunk IMU pitch noise, std (rad). 5e-3 rad (0.3 deg): the static pitch
    accuracy a MEMS IMU's attitude filter reaches (see docs/walking.md)."""
    imu_gyro_std: float = 5e-3
    """Trunk gyro noise, std per 25 ms sample (rad/s): a MEMS gyro's
    rate-noise density of about 0.01 deg/s/sqrt(Hz) gives 1e-3 rad/s in a
    20 Hz band; 5e-3 leaves room for vibration and bias."""
    filter_accel_std: float = 8.0
    """The estimators' process noise: std of the unmodelled acceleration of
    every channel (rad/s^2), chosen by consistency (NEES inside its 95%
    band on the walk; docs/walking.md "Under noise")."""
    filter_accel_std_double: float | None = None
    """``filter_accel_std`` for the holds in double support (walking, not standing) and the hold into
    an exchange (rad/s^2); None = ``filter_accel_std``. There the feet's
    forces change fastest and the commanded acceleration is furthest from
    the real one (docs/walking.md: the NEES of one sigma_a is high there)."""
    initial_std: float = 1e-3
    """The filters' initial estimate is the planned initial state (the robot
    is put down there), with std ``initial_std`` on every channel: the
    paper's S(0) = diag(1e-3). (Started at the first measurement instead,
    with P(0) = R, the first torque acts on the raw noise and 3 of 10 seeds
    fell in the first 75 ms.)"""
    channel_accel_std: tuple[float, ...] | None = None
    """sigma_a per channel (7: the six joints in [stance, swing] labels, then the trunk pitch; rad/s^2)
    for the holds not in double support; None = ``filter_accel_std`` on every channel. The walk's
    unmodelled acceleration differs by an order of magnitude between the channels (the swing leg's
    far more than the stance leg's and the trunk's; docs/walking.md "Under noise")."""
    channel_accel_std_double: tuple[float, ...] | None = None
    """``channel_accel_std`` for the holds in double support and into an exchange; None = the
    single-support values (``channel_accel_std``)."""
    filter_q: float | None = None
    """A fixed process noise Q = filter_q I_14 instead of the sigma_a model: the variance, per 25 ms
    sample, of an independent disturbance on every channel's angle (rad^2) and rate ((rad/s)^2) —
    the paper's Q = 1e-3 (or 1e-9) read on the walk's 14 channels (``SimConfig.filter_process_noise``,
    ``--filter-q VAR``). None: the sigma_a model."""

    def __post_init__(self) -> None:
        for name in ("imu_pitch_std", "imu_gyro_std", "filter_accel_std", "initial_std", "filter_accel_std_double",
                     "filter_q"):
            v = getattr(self, name)
            if v is None and name in ("filter_accel_std_double", "filter_q"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"WalkSensing.{name} must be a finite number > 0, got {v!r}")
        for name in ("channel_accel_std", "channel_accel_std_double"):
            v = getattr(self, name)
            if v is None:
                continue
            try:
                t = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise ParameterError(f"WalkSensing.{name} must be {N_CHANNELS} numbers > 0, got {v!r}") from None
            if len(t) != N_CHANNELS or not all(math.isfinite(x) and x > 0 for x in t) \
                    or any(isinstance(x, bool) for x in v):
                raise ParameterError(f"WalkSensing.{name} must be {N_CHANNELS} finite numbers > 0, got {v!r}")
            object.__setattr__(self, name, t)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "WalkSensing":
        reject_unknown_fields(cls, values)
        return cls(**values)

    def accel_std(self, double: bool) -> float | np.ndarray:
        """The filters' sigma_a for a hold in double support (``double``) or not: a number, or (7,)
        one per channel when ``channel_accel_std`` is set."""
        if self.channel_accel_std is not None:
            if double and self.channel_accel_std_double is not None:
                return np.array(self.channel_accel_std_double)
            return np.array(self.channel_accel_std)
        if double and self.filter_accel_std_double is not None:
            return float(self.filter_accel_std_double)
        return float(self.filter_accel_std)

    def measurement_std(self, joint_variance: float) -> np.ndarray:
        """(14,) std of the measurement noise of each channel (angles, then rates)."""
        sv = math.sqrt(joint_variance)
        return np.array([sv] * 6 + [self.imu_pitch_std] + [sv] * 6 + [self.imu_gyro_std])


# --- coordinates ---------------------------------------------------------------

def channels_of_walker(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(14,) channels [joint angles (6), trunk pitch, joint rates (6), trunk rate] of the walker (q, v) (9 each)."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    return np.concatenate([q[3:9], [q[2] + q[3:6].sum()], v[3:9], [v[2] + v[3:6].sum()]])


def walker_of_channels(x: np.ndarray, ankle: np.ndarray, ankle_height: float) -> tuple[np.ndarray, np.ndarray]:
    """Walker (q, v) (9 each) from the channels ``x`` (14) and the stance ankle's world (x, z) ``ankle``
    (at rest: the ankle does not move): base pitch = trunk pitch - stance ankle, knee, hip; the base
    (the sole point under the ankle) = ankle - h (sin phi, cos phi)."""
    th, om = x[:N_CHANNELS], x[N_CHANNELS:]
    phi = th[6] - th[0:3].sum()
    phid = om[6] - om[0:3].sum()
    s, c = math.sin(phi), math.cos(phi)
    q = np.concatenate([[ankle[0] - ankle_height * s, ankle[1] - ankle_height * c, phi], th[:6]])
    v = np.concatenate([[-ankle_height * c * phid, ankle_height * s * phid, phid], om[:6]])
    return q, v


def channel_accel(a: np.ndarray) -> np.ndarray:
    """(7,) channel accelerations of a walker acceleration ``a`` (9)."""
    return np.concatenate([a[3:9], [a[2] + a[3:6].sum()]])


def _mirror_matrix() -> np.ndarray:
    m = np.zeros((N_CHANNELS, N_CHANNELS))
    m[:6, :6] = -np.eye(6)[::-1]
    m[6, 6] = 1.0
    return np.kron(np.eye(2), m)


_MIRROR = _mirror_matrix()


def mirror_channels(x: np.ndarray) -> np.ndarray:
    """Channels relabelled at the exchange (the plant's mirror map; the trunk pitch stays)."""
    return np.asarray(x, float) @ _MIRROR.T


# --- sensors -------------------------------------------------------------------

class WalkSensors:
    """Joint encoders with variance ``joint_variance`` and the trunk IMU of ``sensing``; ``rng`` of the run."""

    def __init__(self, joint_variance: float, sensing: WalkSensing, rng: np.random.Generator) -> None:
        if not (math.isfinite(joint_variance) and joint_variance >= 0):
            raise ParameterError(f"joint_variance must be a finite number >= 0, got {joint_variance!r}")
        self.sensing = sensing
        self.std = sensing.measurement_std(joint_variance)
        self.rng = rng

    @property
    def R(self) -> np.ndarray:
        """(14, 14) measurement noise covariance (a floor of 1e-12 where a noise is 0)."""
        return np.diag(np.maximum(self.std ** 2, 1e-12))

    def measure(self, x_true: np.ndarray) -> np.ndarray:
        """y = x + v, one draw of 14 normals."""
        return x_true + self.std * self.rng.standard_normal(2 * N_CHANNELS)


# --- estimators ----------------------------------------------------------------

def _model(T: float, accel_std, q_variance: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, G, Q) of the channels' double integrator over a hold of ``T`` s. ``accel_std``: sigma_a,
    one number for every channel or (7,) one per channel (rad/s^2); ``q_variance`` not None:
    Q = q_variance I_14 instead (:attr:`WalkSensing.filter_q`)."""
    n = N_CHANNELS
    F = np.block([[np.eye(n), T * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    G = np.vstack([0.5 * T * T * np.eye(n), T * np.eye(n)])
    if q_variance is not None:
        return F, G, float(q_variance) * np.eye(2 * n)
    s = np.broadcast_to(np.asarray(accel_std, float), (n,))
    # continuous white-noise acceleration of spectral density accel_std^2 T (Bar-Shalom, Li,
    # Kirubarajan 6.2.2): full rank, unlike the piecewise-constant G G^T, whose rank-1 Q would
    # tie every angle increment to its rate increment exactly
    block = np.array([[T ** 4 / 3, T ** 3 / 2], [T ** 3 / 2, T ** 2]])
    Q = np.kron(block, np.diag(s ** 2))
    return F, G, Q


class RawFeedback:
    """No estimator: the estimate is the measurement (``P`` = R, for the NEES)."""

    name = "none"

    def __init__(self, R: np.ndarray, x0: np.ndarray, P0: np.ndarray, T: float, accel_std,
                 q_variance: float | None = None, seed: int = 0) -> None:
        self.R = R
        self.x, self.P = np.array(x0, float), R.copy()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.innovation, self.innovation_cov = np.zeros(len(self.x)), self.P_prior + R

    def predict(self, a: np.ndarray, accel_std=None) -> None:
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def update(self, y: np.ndarray) -> None:
        # its "prediction" is the last measurement: innovation y_k - y_(k-1), covariance 2 R (motion
        # between samples ignored, so its NIS is not a consistency test; recorded for comparison)
        self.innovation, self.innovation_cov = np.array(y, float) - self.x_prior, self.P_prior + self.R
        self.x = np.array(y, float)

    def relabel(self) -> None:
        self.x_prior = mirror_channels(self.x_prior)
        self.x = mirror_channels(self.x)


class _ChannelNoise:
    """The process noise of a walk filter: sigma_a (scalar or per channel) switched per hold, or a
    fixed Q = q_variance I."""

    def _init_noise(self, T: float, accel_std, q_variance: float | None) -> np.ndarray:
        self.T, self.q_variance = T, q_variance
        self.accel_std = np.array(accel_std, float)
        self.F, self.G, Q = _model(T, self.accel_std, q_variance)
        return Q

    def _new_Q(self, accel_std) -> np.ndarray | None:
        """The Q of this hold's ``accel_std`` if it changes Q (None: keep it)."""
        if accel_std is None or self.q_variance is not None or np.array_equal(accel_std, self.accel_std):
            return None
        self.accel_std = np.array(accel_std, float)
        return _model(self.T, self.accel_std)[2]


class JointKF(_ChannelNoise):
    """Per-joint (per-channel) Kalman filter on the double integrator driven by the commanded acceleration.

    The model is block-diagonal over the seven channels (module docstring),
    so this 14-state filter is seven independent 2-state filters; it is
    written with the full matrices (14 x 14 is small)."""

    name = "joint-kf"

    def __init__(self, R: np.ndarray, x0: np.ndarray, P0: np.ndarray, T: float, accel_std,
                 q_variance: float | None = None, seed: int = 0) -> None:
        self.Q = self._init_noise(T, accel_std, q_variance)
        self.R = np.asarray(R, float)
        self.x, self.P = np.array(x0, float), np.array(P0, float)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.innovation, self.innovation_cov = np.zeros(len(self.x)), self.P + self.R

    def predict(self, a: np.ndarray, accel_std=None) -> None:
        """Time update with the commanded channel accelerations ``a`` (7); ``accel_std`` sets sigma_a
        (a number or one per channel) from this hold on (None: keep it)."""
        Q = self._new_Q(accel_std)
        if Q is not None:
            self.Q = Q
        self.x = self.F @ self.x + self.G @ a
        self.P = self.F @ self.P @ self.F.T + self.Q
        self.P = 0.5 * (self.P + self.P.T)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def update(self, y: np.ndarray) -> None:
        """Measurement update (y = x + v); keeps the innovation r = y - x^- and its covariance
        S = P^- + R (``innovation``, ``innovation_cov``) for the NIS."""
        S = self.P + self.R
        K = np.linalg.solve(S, self.P).T          # P S^-1 (P, S symmetric)
        r = np.asarray(y, float) - self.x
        self.innovation, self.innovation_cov = r, S
        self.x = self.x + K @ r
        IK = np.eye(len(self.x)) - K
        self.P = IK @ self.P @ IK.T + K @ self.R @ K.T   # Joseph form
        self.P = 0.5 * (self.P + self.P.T)

    def relabel(self) -> None:
        M = _MIRROR
        self.x, self.P = M @ self.x, M @ self.P @ M.T
        self.x_prior, self.P_prior = M @ self.x_prior, M @ self.P_prior @ M.T


def _build_srukf(f, h, Q, R, x0, P0, F, seed):
    return SRUKF(f, h, Q, R, x0, P0=P0)


def _build_ukf(f, h, Q, R, x0, P0, F, seed):
    return UKF(f, h, Q, R, x0, P0=P0)


def _build_ekf(f, h, Q, R, x0, P0, F, seed):
    eye = np.eye(len(x0))
    # the model's exact Jacobians (it is linear), not finite differences
    return EKF(f, h, Q, R, x0, P0=P0, F_jac=lambda x, u: F, H_jac=lambda x: eye)


def _pf_builder(proposal: str):
    def build(f, h, Q, R, x0, P0, F, seed):
        # its own generator from the run's seed, apart from the measurement's: the noise drawn for
        # a seed is the same whichever estimator runs
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7066]))
        return ParticleFilter(f, h, Q, R, x0, P0=P0, n_particles=PF_PARTICLES, seed=rng, proposal=proposal,
                              H=np.eye(len(x0)) if proposal == "optimal" else None)
    return build


#: Particles of the walk's particle filter ('pf').
PF_PARTICLES = 500


class WalkFilter(_ChannelNoise):
    """One of the project's filters (:mod:`t2biped.estimation`: SRUKF, UKF, EKF, particle filter)
    through its public API on the same process model as :class:`JointKF` (f batched over sigma points
    or particles, h = identity), relabelled at the exchange by the same mirror map. The Gaussian
    filters reduce to the Kalman filter on this linear model (to rounding); the particle filter
    (:data:`PF_PARTICLES`, its generator seeded from the run's seed) to within its Monte Carlo error.
    The NIS uses r = y - x^- and S = P^- + R (exact for h = identity; for the particle filter its
    prior moments)."""

    # 'pf' on the walk draws from the optimal importance density (the measurement is linear, H = I):
    # the bootstrap proposal collapses to one particle at the first update (measured: a singular
    # particle covariance at sample 1 with 500 particles; the likelihood is ~7 times tighter than the
    # prior on each of the 7 rates), which the module docstring of t2biped.estimation.pf describes
    _BUILD = {"srukf": _build_srukf, "ukf": _build_ukf, "ekf": _build_ekf, "pf": _pf_builder("optimal")}

    def __init__(self, name: str, R: np.ndarray, x0: np.ndarray, P0: np.ndarray, T: float, accel_std,
                 q_variance: float | None = None, seed: int = 0) -> None:
        self.name = name
        Q = self._init_noise(T, accel_std, q_variance)
        FT, GT = self.F.T.copy(), self.G.T.copy()

        def f(X: np.ndarray, u: np.ndarray) -> np.ndarray:
            return X @ FT + u @ GT

        def h(X: np.ndarray) -> np.ndarray:
            return X

        self.R = np.asarray(R, float)
        self.filter = self._BUILD[name](f, h, Q, self.R, np.array(x0, float), np.asarray(P0, float), self.F, seed)
        self.x_prior, self.P_prior = self.x, self.P
        self.innovation, self.innovation_cov = np.zeros(len(x0)), self.P + self.R

    @property
    def x(self) -> np.ndarray:
        return np.array(self.filter.x)

    @property
    def P(self) -> np.ndarray:
        return np.array(self.filter.P)

    @property
    def Q(self) -> np.ndarray:
        return np.array(self.filter.Q)

    def predict(self, a: np.ndarray, accel_std=None) -> None:
        Q = self._new_Q(accel_std)
        if Q is not None:
            self.filter.Q = Q
        self.filter.predict(np.asarray(a, float))
        self.x_prior, self.P_prior = self.x, self.P

    def update(self, y: np.ndarray) -> None:
        y = np.asarray(y, float)
        self.innovation, self.innovation_cov = y - self.x_prior, self.P_prior + self.R
        self.filter.update(y)

    def relabel(self) -> None:
        self.filter.relabel(mirror_channels, _MIRROR)
        M = _MIRROR
        self.x_prior, self.P_prior = M @ self.x_prior, M @ self.P_prior @ M.T


class WalkSRUKF(WalkFilter):
    """The project's SRUKF (:class:`t2biped.estimation.srukf.SRUKF`, the paper's alpha = 1, beta = 2,
    kappa = 0) on the walk's channel model (:class:`WalkFilter`)."""

    def __init__(self, R: np.ndarray, x0: np.ndarray, P0: np.ndarray, T: float, accel_std,
                 q_variance: float | None = None, seed: int = 0) -> None:
        super().__init__("srukf", R, x0, P0, T, accel_std, q_variance, seed)


def make_walk_estimator(name: str, R: np.ndarray, x0: np.ndarray, P0: np.ndarray, T: float, accel_std,
                        q_variance: float | None = None, seed: int = 0):
    """The walk estimator called ``name`` (one of :data:`WALK_ESTIMATORS`) at (x0, P0), before its first
    update; ``accel_std`` its sigma_a (a number or one per channel), ``q_variance`` a fixed
    Q = q_variance I instead, ``seed`` the run's (the particle filters draw from it)."""
    if name not in WALK_ESTIMATORS:
        raise ParameterError(f"the preview walk's estimator must be one of {WALK_ESTIMATORS}, got {name!r}")
    return resolve(estimator_kind(name).walk_factory)(name, R, x0, P0, T, accel_std, q_variance, seed)


def raw_feedback(name, R, x0, P0, T, accel_std, q_variance=None, seed=0) -> "RawFeedback":
    return RawFeedback(R, x0, P0, T, accel_std)


def joint_kf(name, R, x0, P0, T, accel_std, q_variance=None, seed=0) -> "JointKF":
    return JointKF(R, x0, P0, T, accel_std, q_variance)


def walk_filter(name, R, x0, P0, T, accel_std, q_variance=None, seed=0) -> "WalkFilter":
    return WalkFilter(name, R, x0, P0, T, accel_std, q_variance, seed)


# --- consistency ---------------------------------------------------------------

def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray) -> float:
    """Normalized estimation error squared e^T P^-1 e, e = x_true - x_est."""
    e = np.asarray(x_true, float) - np.asarray(x_est, float)
    return float(e @ np.linalg.solve(P, e))


def nis(innovation: np.ndarray, S: np.ndarray) -> float:
    """Normalized innovation squared r^T S^-1 r of an update's innovation r and its covariance S
    (chi^2 of the measurement dimension for a consistent filter; Bar-Shalom, Li, Kirubarajan 5.4)."""
    r = np.asarray(innovation, float)
    return float(r @ np.linalg.solve(S, r))


def nees_band(dim: int, runs: int = 1, level: float = 0.95) -> tuple[float, float]:
    """Two-sided ``level`` band of the NEES averaged over ``runs`` independent runs, for a consistent
    filter of dimension ``dim``: chi^2_{dim runs} quantiles / runs (Bar-Shalom, Li, Kirubarajan, ch. 5)."""

    from scipy.stats import chi2  # lazy: scipy.stats costs 0.75 s at import, and most walks never ask

    lo, hi = chi2.ppf([(1 - level) / 2, (1 + level) / 2], dim * runs)
    return float(lo / runs), float(hi / runs)

