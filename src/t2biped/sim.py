"""The closed loop of the paper's Figure 2, one single-support step.

Sample k (T = 0.025 s, k = 0 .. N-1):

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
5. true acceleration a(k) = ABA(x(k), tau(k)), true ZMP and margin from it;
   the believed ZMP from x^(k|k) and ABA at the belief, recorded apart
6. estimator time update with tau(k) -> a priori x^-(k+1|k) (row k+1 of
   ``x_prior``; without an estimator that row holds y(k))
7. plant: integrate the true dynamics over T with tau(k) held, add w(k)

This is DESIGN.md's data flow; the look-ahead in step 3 is a mean-only
evaluation of the estimator's process model, so the filter's own time
update (step 6) uses the torque actually applied.

Noise is drawn up front from the run's seed, so every configuration sees
the same w and v for the same seed (common random numbers), and the true
ZMP is never computed from anything but the true state.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import pinocchio as pin

from .choices import CONTROLLERS, ESTIMATORS, FLC_CONTROLLERS, PRESETS
from .control import PID, ComputedTorqueGains, PIDGains, computed_torque, feedforward_torques
from .errors import ParameterError, SimulationError
from .gait import GaitParams, plan_step, set_trunk_pitch, trunk_reference
from .io import RunRecord
from .model import landmarks, stance_model, total_com
from .params import BipedParams, reject_unknown_fields
from .zmp import ground_wrench, margin, zmp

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
    """Fuzzy preset: 'paper' (Table 2, mapped by a FrameMap) or 'calibrated'."""
    process_noise: float = 1e-3
    """Variance of w(k) on each joint angle (rad^2). Paper: 1e-3."""
    process_noise_rates: float | None = None
    """Variance of w(k) on each joint rate ((rad/s)^2); None = process_noise
    (the paper's w ~ N(0, 1e-3 I) on the whole state, read literally)."""
    measurement_noise: float = 1e-3
    """Variance of v(k) on each state component. Paper: 1e-3."""
    kp: float = ComputedTorqueGains.kp
    kv: float = ComputedTorqueGains.kv
    pid: PIDGains = field(default_factory=PIDGains)
    plant_substeps: int = 10
    """Integrator substeps per sample of the true plant (the dynamics'
    default method, Dormand-Prince 5)."""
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
        if self.controller not in CONTROLLERS:
            raise ParameterError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if self.estimator not in ESTIMATORS:
            raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.preset not in PRESETS:
            raise ParameterError(f"preset must be one of {PRESETS}, got {self.preset!r}")
        for name in ("process_noise", "measurement_noise", "initial_std", "noise_floor", "kp", "kv"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value >= 0):
                raise ParameterError(f"SimConfig.{name} must be a finite number >= 0, got {value!r}")
        if not self.noise_floor > 0:
            raise ParameterError(f"SimConfig.noise_floor must be > 0, got {self.noise_floor!r}")
        if self.process_noise_rates is not None:
            if isinstance(self.process_noise_rates, bool):
                raise ParameterError("SimConfig.process_noise_rates must be a variance, got a bool")
            object.__setattr__(self, "process_noise_rates", parse_noise(self.process_noise_rates))
        for name in ("plant_substeps", "n_particles", "filter_substeps"):
            value = getattr(self, name)
            if name == "filter_substeps" and value is None:
                continue
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
                raise ParameterError(f"SimConfig.{name} must be an integer >= 1, got {value!r}")

    @property
    def uses_flc(self) -> bool:
        return self.controller in FLC_CONTROLLERS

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
    rates = config.process_noise if config.process_noise_rates is None else config.process_noise_rates
    q_diag = np.concatenate([np.full(6, config.process_noise), np.full(6, rates)])
    r_diag = np.full(12, config.measurement_noise)
    return q_diag, r_diag


def make_estimator(config: SimConfig, process, x0: np.ndarray, rng_seed: np.random.SeedSequence):
    """The configured estimator on the biped process model, or None."""
    from . import estimation

    if config.estimator == "none":
        return None
    q_diag, r_diag = _noise_covariances(config)
    Q = np.diag(np.maximum(q_diag, config.noise_floor))
    R = np.diag(np.maximum(r_diag, config.noise_floor))
    P0 = np.eye(12) * config.initial_std**2

    def h(X: np.ndarray) -> np.ndarray:
        return X

    if config.estimator == "srukf":
        return estimation.SRUKF(process, h, Q, R, x0, P0)
    if config.estimator == "ukf":
        return estimation.UKF(process, h, Q, R, x0, P0)
    if config.estimator == "ekf":
        return estimation.EKF(process, h, Q, R, x0, P0, F_jac=process.state_jacobian, H_jac=lambda x: np.eye(12))
    proposal = {"proposal": "optimal", "H": np.eye(12)} if config.estimator == "pf-optimal" else {}
    return estimation.ParticleFilter(process, h, Q, R, x0, P0, n_particles=config.n_particles,
                                     seed=int(rng_seed.generate_state(1)[0]), **proposal)


def make_flc(config: SimConfig):
    """The trunk compensator of the configuration (None for pid/ctc)."""
    from .fuzzy import T1FLC, T2FLC, load_preset
    from .trunk import FrameMap, TrunkCompensator, paper_frame_map

    if not config.uses_flc:
        return None
    cls = T2FLC if config.controller == "t2flc" else T1FLC
    flc = cls.from_preset(config.preset)
    if config.preset == "paper":
        g = config.gait
        frame_map = paper_frame_map((g.hip_start, g.hip_end), (g.swing_start, g.swing_end), load_preset("paper"))
    else:
        frame_map = FrameMap()
    return TrunkCompensator(flc, frame_map)


def _estimator_step(step, argument: np.ndarray, k: int, what: str) -> None:
    """Run an estimator step; its numerical failure (NaN from a diverged
    filter) is a failed simulation, not a user's mistake."""
    try:
        step(argument)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SimulationError(f"sample {k}: the estimator diverged in {what}: {exc}") from exc


def believed_zmp(model: pin.Model, data: pin.Data, belief: np.ndarray,
                 acceleration: np.ndarray) -> tuple[np.ndarray, bool]:
    """ZMP the controller believes in, from its state estimate (m).

    A noisy belief can imply a vertical ground reaction <= 0, where no ZMP
    exists; the record then holds the believed CoM's ground projection and
    ``zmp_believed_valid`` is False for that sample (never a NaN).
    """
    q, v = belief[:6], belief[6:]
    force, _ = ground_wrench(model, data, q, v, acceleration)
    if force[2] > 0:
        return zmp(model, data, q, v, acceleration), True
    return total_com(model, data, q)[1][:2], False


def simulate(config: SimConfig | None = None, seed: int = 0, *, compensator=None) -> RunRecord:
    """Run one step of the Figure 2 loop; returns the full record (no disk I/O).

    ``compensator`` (a callable (x_hip, x_ankle) -> trunk-centroid x, m)
    replaces the configured fuzzy controller, e.g. a preset being fitted.
    """
    from .dynamics import BipedProcess

    config = SimConfig() if config is None else config
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    p = config.biped
    model = stance_model(p)
    data = model.createData()
    plan = plan_step(config.gait, p)
    n_samples = plan.t.shape[0]
    dt = config.gait.dt
    plant = BipedProcess(model, dt=dt, substeps=config.plant_substeps)
    filter_kwargs = {} if config.filter_substeps is None else {"substeps": config.filter_substeps}
    process = BipedProcess(stance_model(p), dt=dt, **filter_kwargs)

    noise_seq, filter_seq = np.random.SeedSequence(int(seed)).spawn(2)
    noise_rng = np.random.default_rng(noise_seq)
    q_diag, r_diag = _noise_covariances(config)
    w = noise_rng.standard_normal((n_samples, 12)) * np.sqrt(q_diag)
    v = noise_rng.standard_normal((n_samples, 12)) * np.sqrt(r_diag)

    if compensator is not None and not config.uses_flc:
        raise ParameterError(f"a compensator needs a fuzzy controller configuration (t1flc/t2flc), "
                             f"got controller={config.controller!r}")
    flc = make_flc(config) if compensator is None else compensator
    max_lean = config.gait.max_lean
    lean = np.zeros(n_samples)
    trunk_target = plan.hip[:, 0].copy()  # upright: trunk CoM over the hip
    flc_inputs = np.stack([plan.hip[:, 0], plan.swing_ankle[:, 0]], axis=1)
    lean0 = 0.0
    if flc is not None:
        # The step starts from the pose the trunk controller held at the end
        # of the previous step, not upright: otherwise its first command
        # would be a jump of the trunk reference.
        lean0 = float(trunk_reference(flc(plan.hip[0, 0], plan.swing_ankle[0, 0]), plan.hip[0, 0], p,
                                      max_lean=max_lean))
    x_true = np.zeros((n_samples, 12))
    x_true[0, :6], x_true[0, 6:] = set_trunk_pitch(plan.q[0], lean0), plan.qd[0]
    estimator = make_estimator(config, process, x_true[0].copy(), filter_seq)
    pid = PID.from_model(model, plan.q[0], dt, config.pid) if config.controller == "pid" else None
    tau_ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    gains = ComputedTorqueGains(config.kp, config.kv)
    marks0 = landmarks(model, data, plan.q[0])
    heel, toe = marks0["heel"][0], marks0["toe"][0]

    rec = {name: np.zeros((n_samples, width)) for name, width in (
        ("y_meas", 12), ("x_est", 12), ("x_prior", 12), ("x_ref", 12), ("qdd_ref", 6), ("tau", 6),
        ("a_true", 6), ("zmp_true", 2), ("zmp_believed", 2), ("x_lookahead", 12))}
    believed_valid = np.ones(n_samples, dtype=bool)
    x_prior = x_true[0].copy()
    tau_prev = tau_ff[0]  # the torque that was holding the initial pose

    for k in range(n_samples):
        x = x_true[k]
        y = x + v[k]
        rec["y_meas"][k] = y
        rec["x_prior"][k] = x_prior
        if estimator is None:
            belief = y
        else:
            _estimator_step(estimator.update, y, k, "update")
            belief = np.asarray(estimator.x, dtype=float).copy()
        rec["x_est"][k] = belief

        # Predictable trunk control: the fuzzy controller reads the
        # estimator's prediction of the next sample, made from the newest
        # estimate with the torque still held; without an estimator it reads
        # the measurement. The IK box leans the trunk about the planned hip
        # of the sample the target is for (k+1, or k): about the hip it
        # read instead, the hip's estimation error would enter the lean
        # undamped (measured: 2-5 cm less margin under the paper's noise).
        if estimator is not None:
            source, target_sample = process(belief[None, :], tau_prev)[0], min(k + 1, n_samples - 1)
            if not np.all(np.isfinite(source)):
                raise SimulationError(f"sample {k}: the estimator's prediction diverged (NaN or inf)")
        else:
            source, target_sample = y, k
        rec["x_lookahead"][k] = source
        if flc is not None:
            marks = landmarks(model, data, source[:6])
            x_hip, x_ankle = marks["hip"][0], marks["swing_ankle"][0]
            flc_inputs[k] = (x_hip, x_ankle)
            trunk_target[k] = float(flc(x_hip, x_ankle))
            lean[k] = trunk_reference(trunk_target[k], plan.hip[target_sample, 0], p, max_lean=max_lean)

        q_ref = set_trunk_pitch(plan.q[k], lean[k])
        rec["x_ref"][k, :6], rec["x_ref"][k, 6:] = q_ref, plan.qd[k]
        rec["qdd_ref"][k] = plan.qdd[k]
        if pid is not None:
            tau = pid(belief[:6], belief[6:], q_ref, plan.qd[k], tau_ff[k] if config.pid.feedforward else 0.0)
        else:
            tau = computed_torque(model, data, belief[:6], belief[6:], q_ref, plan.qd[k], plan.qdd[k], gains)
        rec["tau"][k] = tau
        tau_prev = tau

        a_true = pin.aba(model, data, x[:6], x[6:], tau)
        rec["a_true"][k] = a_true
        force, _ = ground_wrench(model, data, x[:6], x[6:], a_true)
        if not force[2] > 0:
            raise SimulationError(f"sample {k} (t = {plan.t[k]:.3f} s): the vertical ground reaction is "
                                  f"{force[2]:.3g} N, the stance foot would leave the ground: the robot "
                                  "has fallen and single support no longer holds")
        rec["zmp_true"][k] = zmp(model, data, x[:6], x[6:], a_true)
        a_believed = pin.aba(model, data, belief[:6], belief[6:], tau)
        rec["zmp_believed"][k], believed_valid[k] = believed_zmp(model, data, belief, a_believed)

        if k + 1 == n_samples:
            break
        if estimator is not None:
            _estimator_step(estimator.predict, tau, k, "predict")
            x_prior = np.asarray(estimator.x_prior, dtype=float).copy()
        else:
            x_prior = y  # no estimator: the last measurement is all it knows
        x_true[k + 1] = plant(x[None, :], tau)[0] + w[k]
        if not np.all(np.isfinite(x_true[k + 1])):
            raise SimulationError(f"sample {k + 1}: the plant state diverged (NaN or inf)")

    x_margin = margin(rec["zmp_true"][:, 0], heel, toe)
    arrays = dict(rec, t=plan.t.copy(), x_true=x_true, margin=x_margin,
                  margin_believed=margin(rec["zmp_believed"][:, 0], heel, toe),
                  trunk_target=trunk_target, lean_ref=lean, flc_inputs=flc_inputs,
                  zmp_believed_valid=believed_valid)
    meta = {"heel_x": float(heel), "toe_x": float(toe), "dt": dt,
            "estimator_recoveries": int(getattr(estimator, "n_recoveries", 0) or 0)}
    meta.update(run_metrics(arrays, heel, toe))
    return RunRecord(arrays=arrays, config=config.to_dict(), seed=int(seed), meta=meta)


def run_metrics(arrays, heel: float, toe: float) -> dict[str, Any]:
    """Margins from the true ZMP and the estimation error of one run.

    MSE: the paper's (1/Nr) sum_r sum_k [x(k) - x^_r(k)]^2 is read per
    sample, (1/N) sum_k, since its Figure 4 values (~4e-4 rad^2) are below
    the 1e-3 measurement variance; ``mse_per_joint`` is that for each joint
    angle and ``mse`` their mean over the six joints.
    """
    m = margin(arrays["zmp_true"][:, 0], heel, toe)
    err2 = (arrays["x_true"][:, :6] - arrays["x_est"][:, :6]) ** 2
    per_joint = err2.mean(axis=0)
    return {"mzsm": float(m.mean()), "min_margin": float(m.min()),
            "samples_outside": int(np.count_nonzero(m < 0)),
            "mse": float(per_joint.mean()), "mse_per_joint": per_joint.tolist()}


def summarize(record: RunRecord) -> dict[str, Any]:
    """The numbers a user looks at first, recomputed from the record's arrays."""
    return run_metrics(record, record.meta["heel_x"], record.meta["toe_x"])
