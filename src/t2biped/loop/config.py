"""What defines a run of the Figure 2 loop besides its seed: :class:`SimConfig`.

Every choice the paper leaves open is a named, documented, validated field
here (noise levels and where the noise enters, plant, model error, gains,
integrators, estimator settings, gait, robot); :mod:`t2biped.sim` runs it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from ..choices import CONTROLLERS, ESTIMATORS, GAITS, NOISE_READINGS, PLANTS, PRESETS, is_preset_file
from ..control.joint import ComputedTorqueGains, PIDGains
from ..dynamics.exchange import SUPPORTS
from ..errors import ParameterError
from ..gaits.paper_step import GaitParams
from ..gaits.preview import PreviewGaitParams
from ..robot.params import BipedParams, reject_unknown_fields
from ..walk.sensing import WALK_ESTIMATORS, WalkSensing
from .registry import controller_kind, estimator_kind, gait_kind, plant_kind

__all__ = ["SimConfig", "parse_noise", "NOISE_LEVELS"]

#: Estimators of the preview walk (:mod:`t2biped.walk.sensing`) and of the paper's step (the stage loop).
PREVIEW_ESTIMATORS = WALK_ESTIMATORS
#: Controllers of the preview walk (t2biped.walk.trunk.WALK_CONTROLLERS).
PREVIEW_CONTROLLERS = tuple(name for name in CONTROLLERS if controller_kind(name).walk)
PAPER_ESTIMATORS = tuple(e for e in ESTIMATORS if estimator_kind(e).paper_step)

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
    for the linear measurement y = x + v). The preview walk takes 'none',
    'joint-kf' (its per-joint Kalman filter) or 'srukf' (the SRUKF on the same
    per-joint model), :mod:`t2biped.walk.sensing`; 'joint-kf' runs there only."""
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
    (:func:`t2biped.robot.uncertainty.plant_params_for_seed`); the controllers and
    estimators keep the nominal model (eq. 33's M^, C^, G^). 0: the nominal
    plant, bit for bit."""
    payload: float = 0.0
    """Extra mass carried at the plant's trunk CoM (kg, >= 0); unknown to the
    controllers and estimators."""
    impact_support: str = "auto"
    """Multi-step walks on the rigid plant: which points of the old stance
    foot may stay on the ground through the touch-down impact ('single':
    none, released; 'toe', 'heel', 'flat'; 'auto': the first of those that
    is consistent, :func:`t2biped.dynamics.exchange.impact_map`)."""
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
    (:mod:`t2biped.dynamics.integration`, ``t2biped bench integrators``): DP5 x 3 is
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
    gait_name: str = "paper"
    """Which gait: 'paper' (the paper's step, ``gait``) or 'preview' (ZMP preview
    control with double support, ``preview``; :mod:`t2biped.walk.loop`).
    The preview walk takes its number of steps from ``gait.steps`` (what
    ``--steps`` sets for both gaits) and runs with the whole-body computed
    torque, alone (controller 'ctc') or under the fuzzy trunk control
    ('t1flc', 't2flc' with ``preset``; :mod:`t2biped.walk.trunk`). With ``measurement_noise`` = 0 and estimator
    'none' it feeds back the true state (issue 21's walk); otherwise the
    controller sees the joints with v of variance ``measurement_noise``, the
    trunk IMU of ``walk_sensing`` and the base rebuilt from the stance leg,
    through the estimator ('none': the raw measurement;
    :mod:`t2biped.walk.sensing`). The process noise may only be the
    ``model`` reading there (the walk's filters take their Q from
    ``walk_sensing.filter_accel_std``)."""
    preview: PreviewGaitParams = field(default_factory=PreviewGaitParams)
    """Settings of the preview walk (its ``steps`` is replaced by ``gait.steps``)."""
    walk_sensing: WalkSensing = field(default_factory=WalkSensing)
    """The preview walk's trunk IMU and its filters' process noise (:class:`t2biped.walk.sensing.WalkSensing`)."""
    biped: BipedParams = field(default_factory=BipedParams)

    def __post_init__(self) -> None:

        if isinstance(self.preset, str) and self.preset.endswith(".toml") and not is_preset_file(self.preset):
            raise ParameterError(f"SimConfig.preset: no preset file {self.preset!r}")
        preset_choices = (self.preset,) if is_preset_file(self.preset) else PRESETS
        for name, allowed in (("controller", CONTROLLERS), ("estimator", ESTIMATORS), ("preset", preset_choices),
                              ("process_noise_on", NOISE_READINGS), ("plant", PLANTS),
                              ("impact_support", SUPPORTS), ("gait_name", GAITS)):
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
        kind, gait = plant_kind(self.plant), gait_kind(self.gait_name)
        if not (kind.walk_model_error if gait.walk_loop else kind.model_error) \
                and (self.model_error or self.payload):
            raise ParameterError("SimConfig.model_error and payload need plant='rigid' on the paper's step "
                                 "(the MuJoCo plant builds one model for its batch; the preview walk takes "
                                 "them on both plants)")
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
        if gait.walk_loop:
            if self.controller not in PREVIEW_CONTROLLERS or self.estimator not in PREVIEW_ESTIMATORS:
                raise ParameterError(f"SimConfig.gait_name={self.gait_name!r} runs with a controller of "
                                     f"{PREVIEW_CONTROLLERS} (the whole-body computed torque, alone or with the "
                                     f"fuzzy trunk control; no PID on the walk) and an estimator of "
                                     f"{PREVIEW_ESTIMATORS}, got controller {self.controller!r}, estimator "
                                     f"{self.estimator!r}")
            if (self.process_noise or self.rate_noise or self.process_noise_torque) \
                    and self.process_noise_on not in gait.readings:
                raise ParameterError(f"SimConfig.gait_name={self.gait_name!r} takes the process noise under the "
                                     f"readings {gait.readings}, got process_noise_on {self.process_noise_on!r}")
        elif self.estimator not in PAPER_ESTIMATORS:
            raise ParameterError(f"SimConfig.estimator {self.estimator!r} runs on the preview walk only "
                                 f"(gait_name='preview'); the paper's step takes one of {PAPER_ESTIMATORS}")
        for name, cls in (("pid", PIDGains), ("gait", GaitParams), ("biped", BipedParams),
                          ("preview", PreviewGaitParams), ("walk_sensing", WalkSensing)):
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"SimConfig.{name} must be a {cls.__name__}, "
                                     f"got {type(getattr(self, name)).__name__}")

    @property
    def uses_flc(self) -> bool:
        return controller_kind(self.controller).fuzzy

    @property
    def preview_sensed(self) -> bool:
        """A preview walk whose controller sees the measurement (``measurement_noise`` > 0 or an
        estimator), not the true state."""
        return self.measurement_noise > 0 or estimator_kind(self.estimator).filters

    @property
    def rate_noise(self) -> float:
        """Variance of w on each joint rate ((rad/s)^2)."""
        return self.process_noise if self.process_noise_rates is None else self.process_noise_rates

    @property
    def deterministic(self) -> bool:
        """No random input reaches this configuration's runs (every seed gives the same record)."""
        plant_noise = self.process_noise_on != "model" and (self.process_noise > 0 or self.rate_noise > 0
                                                             or bool(self.process_noise_torque))
        random_filter = estimator_kind(self.estimator).random
        if gait_kind(self.gait_name).walk_loop and self.preview_sensed:
            return False  # the trunk IMU's noise is drawn even with measurement_noise = 0
        return not plant_noise and self.measurement_noise == 0 and not random_filter and self.model_error == 0

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["pid"] = asdict(self.pid)
        out["gait"] = asdict(self.gait)
        if not gait_kind(self.gait_name).walk_loop:
            # the stage loop's runs keep the records (and cache keys) they had before the preview gait
            del out["gait_name"], out["preview"], out["walk_sensing"]
        else:
            out["preview"] = self.preview.to_dict()
            out["walk_sensing"] = self.walk_sensing.to_dict()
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
        if isinstance(kwargs.get("preview"), dict):
            kwargs["preview"] = PreviewGaitParams.from_dict(kwargs["preview"])
        if isinstance(kwargs.get("walk_sensing"), dict):
            kwargs["walk_sensing"] = WalkSensing.from_dict(kwargs["walk_sensing"])
        if isinstance(kwargs.get("biped"), dict):
            kwargs["biped"] = BipedParams.from_dict(kwargs["biped"])
        return cls(**kwargs)
