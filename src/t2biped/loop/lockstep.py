"""The closed loop of the paper's Figure 2 for a batch of runs in lockstep: the stages, built once.

:func:`simulate_many` turns the configuration into its parts once (plan,
plant, estimator bank, fuzzy compensator, noise), builds the list of
stages (:mod:`t2biped.loop.stages`) and runs::

    for k in samples:
        for stage in sample_stages: stage(k, state)
        if k is the last sample: break
        for stage in passage_stages: stage(k, state)

The module docstring of :mod:`t2biped.sim` describes the data flow and the
readings of the noise.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..control.joint import PID, ComputedTorqueGains, feedforward_torques
from ..dynamics.exchange import exchange_jacobian
from ..dynamics.process import BipedProcess
from ..dynamics.touchdown import touchdown_map
from ..errors import ParameterError
from ..gaits.paper_step import GaitParams, set_trunk_pitch, trunk_reference
from ..records.run_files import RunRecord
from ..robot.model import stance_model
from ..robot.params import BipedParams
from . import stages as st
from .build import _noise_covariances, make_estimator, make_flc, make_plant, make_run_batch_estimator, torque_noise
from .config import SimConfig
from .estimators import BatchedBank, EstimatorBank, PerRunBank
from .recorder import allocate_rows, finish_records
from .registry import controller_kind, estimator_kind, gait_kind, plant_kind, resolve
from .state import BatchState, RunState

__all__ = ["simulate_many", "simulate_runs", "simulate", "EstimatorWrapper", "Parts", "build_parts", "initial_state",
           "build_stages", "run_stages", "RUN_NOISE_FIELDS", "shared_config"]

#: ``wrap(estimator, batched)`` -> the estimator the loop uses (a timer, say);
#: called once per estimator built.
EstimatorWrapper = Callable[[Any, bool], Any]


def check_seed(seed: Any) -> int:
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


@functools.lru_cache(maxsize=16)
def _setup(params: BipedParams, gait_name: str, settings: GaitParams):
    """The stance model and the plan of the registry's gait ``gait_name`` (its ``Gait`` class
    on ``settings``), built once per process per (robot, gait).

    Shared read-only: the loop and its plants make their own ``Data``; the
    plan's arrays are only read.
    """
    gait = resolve(gait_kind(gait_name).gait)(settings)
    return stance_model(params), gait.plan(params)


#: The :class:`SimConfig` fields in which the runs of one lockstep batch may differ
#: (:func:`simulate_runs`): the noise levels and where the process noise enters. The plan,
#: plant, filter, controller and robot are the batch's.
RUN_NOISE_FIELDS = ("process_noise", "process_noise_rates", "process_noise_torque", "measurement_noise",
                    "process_noise_on")


def shared_config(configs: Sequence[SimConfig]) -> SimConfig:
    """The configuration the runs of a batch share (the first), after checking that every other one
    differs from it in :data:`RUN_NOISE_FIELDS` only; a :class:`ParameterError` names the field."""
    first = configs[0]
    noise = {name: getattr(first, name) for name in RUN_NOISE_FIELDS}
    for b, config in enumerate(configs):
        if config is first or config == first or dataclasses.replace(config, **noise) == first:
            continue
        fields = [f.name for f in dataclasses.fields(first)
                  if f.name not in RUN_NOISE_FIELDS and getattr(config, f.name) != getattr(first, f.name)]
        raise ParameterError(f"the runs of one lockstep batch may differ only in {', '.join(RUN_NOISE_FIELDS)}; "
                             f"run {b} differs from run 0 in {', '.join(fields)}")
    return first


def _noise_key(config: SimConfig) -> tuple:
    return tuple(getattr(config, name) for name in RUN_NOISE_FIELDS)


@dataclass
class _Noise:
    """Every run's noise, drawn up front from its seed (common random numbers)."""

    V: np.ndarray
    """(B, N, 12) measurement noise v."""
    w_state: np.ndarray
    """(B, N, 12) the ``state`` reading's w (zeros under the others)."""
    tau_dist: np.ndarray
    """(B, N, 6) the ``torque`` reading's disturbance (zeros under the others)."""
    filter_seqs: list


def _draw_noise(configs: Sequence[SimConfig], seeds: Sequence[int], n_samples: int,
                tau_sigma: np.ndarray) -> _Noise:
    """Each run's draws from its seed, scaled by its own configuration's noise and reading;
    ``tau_sigma`` (B, 6) the torque reading's scale per run."""
    B = len(seeds)
    V = np.zeros((B, n_samples, 12))
    w_state = np.zeros((B, n_samples, 12))
    tau_dist = np.zeros((B, n_samples, 6))
    filter_seqs = []
    for b, (config, seed) in enumerate(zip(configs, seeds)):
        q_diag, r_diag = _noise_covariances(config)
        noise_seq, filter_seq = np.random.SeedSequence(seed).spawn(2)
        noise_rng = np.random.default_rng(noise_seq)
        # Same draws under every reading: the state reading scales them by
        # sqrt(Q), the torque reading drives the disturbance with the rate half.
        W = noise_rng.standard_normal((n_samples, 12))
        V[b] = noise_rng.standard_normal((n_samples, 12)) * np.sqrt(r_diag)
        if config.process_noise_on == "state":
            w_state[b] = W * np.sqrt(q_diag)
        elif config.process_noise_on == "torque":
            tau_dist[b] = W[:, 6:] * tau_sigma[b]
        filter_seqs.append(filter_seq)
    return _Noise(V, w_state, tau_dist, filter_seqs)


def _bank(configs: Sequence[SimConfig], process: Any, x0: np.ndarray, noise: _Noise, Q_process: list,
          wrap: EstimatorWrapper | None) -> EstimatorBank:
    if estimator_kind(configs[0].estimator).batched:
        filter_ = make_run_batch_estimator(configs, process, x0.copy(), Q_process)
        return BatchedBank(wrap(filter_, True) if wrap else filter_)
    filters = []
    for config, seq, Q in zip(configs, noise.filter_seqs, Q_process):
        est = make_estimator(config, process, x0.copy(), seq, Q)
        filters.append(wrap(est, False) if (wrap and est is not None) else est)
    return PerRunBank(filters)


@dataclass
class Parts:
    """The loop's parts, turned from the configuration once (read-only while the loop runs)."""

    config: SimConfig
    """The batch's configuration (:func:`shared_config`); each run's own is in ``run_configs``."""
    run_configs: list
    model: Any
    data: Any
    plan: Any
    plant: Any
    process: Any
    flc: Any
    bank: EstimatorBank
    noise: _Noise
    x0: np.ndarray
    tau_ff: np.ndarray
    tau_sigma: np.ndarray
    """(B, 6) each run's torque-disturbance std (N m; zeros but under the ``torque`` reading)."""
    support: np.ndarray
    """(N, 2) the plan's support polygon [x_min, x_max] per sample, in the stance model's frame (m)."""
    exchanges: frozenset

    def impact(self, x: np.ndarray) -> np.ndarray:
        """The support exchange on a state (the foot put flat, the impact, then the mirror map): the plant's."""
        return touchdown_map(x, self.config.biped, self.config.impact_support).x_post

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """The Jacobian of :meth:`impact` at x."""
        return exchange_jacobian(x, self.config.biped, self.config.impact_support)


def build_parts(config: SimConfig, seeds: Sequence[int], compensator: Any = None,
                estimator_wrapper: EstimatorWrapper | None = None,
                run_configs: Sequence[SimConfig] | None = None) -> Parts:
    """Plan, plant, estimators, fuzzy compensator and noise of a batch, from the configuration
    (``run_configs``: one per run, differing from ``config`` in :data:`RUN_NOISE_FIELDS` only)."""
    B, p = len(seeds), config.biped
    run_configs = [config] * B if run_configs is None else list(run_configs)
    model, plan = _setup(p, config.gait_name, config.gait)
    data = model.createData()
    process = BipedProcess(model, dt=config.gait.dt, **({} if config.filter_substeps is None
                                                        else {"substeps": config.filter_substeps}))
    plant = make_plant(config, model, B, seeds)
    flc = make_flc(config) if compensator is None else compensator
    lean0 = 0.0
    if flc is not None:
        # The step starts from the pose the trunk controller held at the end of
        # the previous step, not upright: otherwise its first command would be a
        # jump of the trunk reference.
        lean0 = float(trunk_reference(flc(plan.hip[0, 0], plan.swing_ankle[0, 0]), plan.hip[0, 0], p,
                                      max_lean=config.gait.max_lean))
    x0 = np.concatenate([set_trunk_pitch(plan.q[0], lean0), plan.qd[0]])
    tau_ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)
    # the plan's support polygon per sample, moved into the stance model's frame
    support = np.asarray(plan.support, dtype=float) - np.asarray(plan.support_origin, dtype=float)[:, None]
    tau_sigma, Q_process = np.zeros((B, 6)), [None] * B
    torque: dict[tuple, tuple] = {}  # the torque reading's (sigma, Q) per noise setting, made once
    for b, run_config in enumerate(run_configs):
        if run_config.process_noise_on == "torque":
            key = _noise_key(run_config)
            if key not in torque:
                torque[key] = torque_noise(run_config, model, x0, tau_ff[0], process)
            tau_sigma[b], Q_process[b] = torque[key]
    noise = _draw_noise(run_configs, seeds, plan.t.shape[0], tau_sigma)
    bank = _bank(run_configs, process, x0, noise, Q_process, estimator_wrapper)
    return Parts(config, run_configs, model, data, plan, plant, process, flc, bank, noise, x0, tau_ff, tau_sigma,
                 support=support,
                 exchanges=frozenset(int(k) for k in plan.exchanges))  # samples that start a new step


def initial_state(parts: Parts, seeds: Sequence[int]) -> BatchState:
    """The batch at sample 0: every run active, at x0, with the torque holding the initial pose."""
    config, plan, x0 = parts.config, parts.plan, parts.x0
    B, n_samples = len(seeds), plan.t.shape[0]
    runs = [RunState(s) for s in seeds]
    if controller_kind(config.controller).pid:
        for run in runs:
            run.pid = PID.from_model(parts.model, plan.q[0], config.gait.dt, config.pid)
    parts.plant.reset(np.repeat(x0[None], B, axis=0))
    return BatchState(runs=runs, rec=allocate_rows(B, n_samples, parts.support),
                      lean=np.zeros((B, n_samples)),
                      trunk_target=np.repeat(plan.hip[None, :, 0], B, axis=0),  # upright: CoM over the hip
                      flc_inputs=np.repeat(np.stack([plan.hip[:, 0], plan.swing_ankle[:, 0]], axis=1)[None],
                                           B, axis=0),
                      x_prior=np.repeat(x0[None], B, axis=0), tau_prev=np.repeat(parts.tau_ff[:1], B, axis=0),
                      stance_x=np.zeros(B), active=np.ones(B, dtype=bool))


def build_stages(parts: Parts) -> tuple[list, list]:
    """The stages of a sample, and those of the passage to the next one (module docstring)."""
    config, plant, plan, model, data = parts.config, parts.plant, parts.plan, parts.model, parts.data
    uses_estimator = estimator_kind(config.estimator).filters
    n_samples = plan.t.shape[0]
    sample = [
        st.Measure(plant, parts.noise.V),
        st.Estimate(parts.bank),
        st.LookAhead(parts.process if uses_estimator else None, parts.exchanges, parts.impact, n_samples),
        *([st.TrunkTarget(parts.flc, model, data, plan, config.biped, config.gait.max_lean)]
          if parts.flc is not None else []),
        st.JointReference(plan),
        st.JointControl(model, data, plan, ComputedTorqueGains(config.kp, config.kv), parts.tau_ff,
                        config.pid.feedforward),
        st.PlantStep(plant, model, data, parts.noise.tau_dist, plan.t, parts.support,
                     stop_at_tip=config.stop_at_tip and plant_kind(config.plant).tip_is_fall),
    ]
    passage = [
        st.Predict(parts.bank if uses_estimator else None),
        *([st.Disturb(plant, parts.noise.w_state)]
          if any(c.process_noise_on == "state" for c in parts.run_configs) else []),
        st.Exchange(plant, parts.bank, parts.exchanges, parts.impact, parts.jacobian),
        st.CheckPlant(plant),
    ]
    return sample, passage


def run_stages(state: BatchState, sample: Sequence[Any], passage: Sequence[Any], n_samples: int) -> None:
    """``for k: sample stages; unless k is the last sample, passage stages`` until no run is active."""
    for k in range(n_samples):
        if not state.refresh().size:
            break
        for stage in sample:
            stage(k, state)
        if k + 1 == n_samples:
            break
        for stage in passage:
            stage(k, state)


def simulate_many(config: SimConfig | None = None, seeds: Sequence[int] = (0,), *, compensator=None,
                  errors: str = "raise", estimator_wrapper: EstimatorWrapper | None = None) -> list:
    """Run the Figure 2 loop for every seed, in lockstep; one record per seed, in order.

    All runs share one plant call per sample (``B`` = number of seeds). A
    run that falls physically stops at the fall (its record ends there);
    a run whose estimator or plant diverges numerically fails with a
    :class:`~t2biped.errors.SimulationError`: raised (``errors="raise"``,
    the first one) or put in that run's place in the list
    (``errors="return"``). ``compensator`` (a callable (x_hip, x_ankle) ->
    trunk-centroid x, m) replaces the configured fuzzy controller, e.g. a
    preset being fitted. ``estimator_wrapper(estimator, batched)`` wraps
    every estimator built (a timer: :func:`t2biped.experiments.timing.estimator_timer`).
    """
    config = SimConfig() if config is None else config
    return simulate_runs([config] * len(seeds), seeds, compensator=compensator, errors=errors,
                         estimator_wrapper=estimator_wrapper)


def simulate_runs(configs: Sequence[SimConfig], seeds: Sequence[int], *, compensator=None,
                  errors: str = "raise", estimator_wrapper: EstimatorWrapper | None = None) -> list:
    """:func:`simulate_many` for runs with a configuration each, one lockstep batch: the configurations
    may differ in :data:`RUN_NOISE_FIELDS` only (the noise levels and reading), so a grid's seeds,
    noise levels and readings of one controller and estimator step together. Run b's record is
    ``simulate(configs[b], seeds[b])``'s, bit for bit: every per-run quantity is its own (noise,
    filter Q and R), and the batched parts compute each run apart from the others.
    """
    if len(configs) != len(seeds):
        raise ParameterError(f"simulate_runs needs one configuration per seed, got {len(configs)} and {len(seeds)}")
    if not seeds:
        raise ParameterError("simulate_many needs at least one seed")
    config = shared_config(configs)
    runner = gait_kind(config.gait_name).runner
    if runner is not None:  # a gait with its own walk (noise-free, deterministic): one per seed
        return [resolve(runner)(c, check_seed(s)) for c, s in zip(configs, seeds)]
    if errors not in ("raise", "return"):
        raise ParameterError(f"errors must be 'raise' or 'return', got {errors!r}")
    seeds = [check_seed(s) for s in seeds]
    if compensator is not None and not config.uses_flc:
        raise ParameterError(f"a compensator needs a fuzzy controller configuration (t1flc/t2flc), "
                             f"got controller={config.controller!r}")
    parts = build_parts(config, seeds, compensator, estimator_wrapper, run_configs=configs)
    state = initial_state(parts, seeds)
    run_stages(state, *build_stages(parts), parts.plan.t.shape[0])
    return finish_records(state, plan=parts.plan, configs=parts.run_configs, bank=parts.bank,
                          support=parts.support, exchanges=parts.exchanges, w_state=parts.noise.w_state,
                          tau_dist=parts.noise.tau_dist, tau_sigma=parts.tau_sigma, errors=errors)


def simulate(config: SimConfig | None = None, seed: int = 0, *, compensator=None,
             estimator_wrapper: EstimatorWrapper | None = None) -> RunRecord:
    """Run one step of the Figure 2 loop; returns the full record (no disk I/O).

    The one-run case of :func:`simulate_many`: ``simulate(c, s)`` equals
    ``simulate_many(c, [s])[0]``. A numerical divergence raises
    :class:`~t2biped.errors.SimulationError`; a fall does not (see
    ``summarize(record)["fell"]``).
    """
    return simulate_many(config, [check_seed(seed)], compensator=compensator,
                         estimator_wrapper=estimator_wrapper)[0]
