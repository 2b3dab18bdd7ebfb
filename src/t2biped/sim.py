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
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from .build import (BATCHED_ESTIMATORS, _noise_covariances, make_batch_estimator, make_estimator, make_flc,
                    make_plant, torque_noise)
from .config import NOISE_LEVELS, SimConfig, parse_noise
from .control import PID, ComputedTorqueGains, computed_torque, feedforward_torques
from .errors import ParameterError, SimulationError
from .gait import GaitParams, set_trunk_pitch, trunk_reference
from .walk_plan import plan_walk
from .io import RunRecord
from .metrics import run_metrics, summarize
from .model import landmarks, stance_model, total_com
from .params import BipedParams
from .zmp import ground_point, ground_wrench, margin

__all__ = ["SimConfig", "simulate", "simulate_many", "summarize", "run_metrics", "parse_noise",
           "torque_noise", "make_estimator", "make_batch_estimator", "make_flc", "believed_zmp", "flat_foot_zmp", "NOISE_LEVELS"]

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
    if config.gait_name == "preview":  # noise-free and deterministic: one walk per seed, same numbers
        from .preview_walk import preview_record

        return [preview_record(config, _check_seed(s)) for s in seeds]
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
