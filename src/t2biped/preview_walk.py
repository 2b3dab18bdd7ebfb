r"""Drive the preview-control walk (:mod:`t2biped.gaits.preview`) on a plant.

:func:`walk_preview` runs the plan at the paper's 25 ms zero-order hold
with the whole-body computed torque (:mod:`t2biped.whole_body`), contacts
switched on the plan's schedule, and returns a :class:`WalkResult`: the
arrays keep the run records' names (``margin``, ``zmp_true``, ``cop``,
``foot_pitch``, ``swing_clearance``, ``step_index``) and the summary keys
(``steps_walked``, ``fell``, ``tipped``, ``fall_time``).

* ``plant="mujoco"``: :class:`t2biped.plants.mujoco.MujocoPlant`, both
  feet free on a floor. ZMP and margins come from the **measured** contact
  forces (the CoP of each foot and of the total), never from accelerations.
  The support passes to the front foot at the end of double support by the
  plant's relabelling :meth:`~t2biped.plants.mujoco.MujocoPlant.exchange`.
* ``plant="rigid"``: :class:`t2biped.plants.rigid_walk.RigidWalkPlant`,
  the welded stance foot with the swing sole closed onto the floor by
  ``pin.constraintDynamics`` in double support.

The margin of sample k (start of the hold): in single support the
distance of the stance foot's CoP to the nearer edge of its sole; in double
support that of the total CoP to the hull of both soles; ``foot_margin``
holds each foot's own CoP margin in its own sole (NaN when the foot is
unloaded). A planned-flat foot whose pitch exceeds the plant's fall
criterion, or a foot the plan has on the floor with a negative margin of
its own CoP, is a tip.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .gaits.preview import PreviewGaitParams, PreviewPlan, plan_preview_walk
from .robot.params import BipedParams, DEFAULT_PARAMS
from .walk_sensing import (N_CHANNELS, WalkSensing, WalkSensors, channel_accel, channels_of_walker,
                           make_walk_estimator, nees, nees_band, nis, walker_of_channels)
from .control.ik_box import set_trunk_pitch
from .walk_trunk import MAX_TRUNK_RATE, WalkTrunkControl, walk_trunk
from .whole_body import WholeBodyController, WholeBodyGains

__all__ = ["WalkResult", "walk_preview", "format_walk", "preview_record",
           "PHASES", "format_choice"]

#: Feed-forward choices of :func:`walk_preview`.
FEEDFORWARDS = ("midpoint", "sample")
#: Codes of the ``phase`` array of a preview-walk record.
PHASES = ("stand", "single", "double")


@dataclass
class WalkResult:
    """A preview walk on one plant: per-sample arrays (N = samples run) and a summary."""

    plant: str
    plan: PreviewPlan
    arrays: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)


def _sole_margin(x: float, heel: float, toe: float) -> float:
    return float(min(x - heel, toe - x))


def walk_preview(gait: PreviewGaitParams | None = None, plant: str = "mujoco", params: BipedParams | None = None,
                 gains: WholeBodyGains | None = None, contact=None, scuff_height: float = 1e-3,
                 feedforward: str = "midpoint", measurement_noise: float | None = None,
                 sensing: WalkSensing | None = None, estimator: str = "none", seed: int = 0,
                 controller: str = "ctc", preset: Any = "walk", frame_map=None,
                 max_trunk_rate: float = MAX_TRUNK_RATE, torque_noise: float | None = None,
                 model_error: float = 0.0, payload: float = 0.0) -> WalkResult:
    """Walk the preview plan on ``plant`` ("mujoco" or "rigid").

    ``measurement_noise`` None (default): noise-free, the true state fed
    back (issue 21's walk, bit for bit). A variance (>= 0, the paper's
    v: 1e-3): the controller sees the joints with that noise and the trunk
    IMU of ``sensing`` (:mod:`t2biped.walk_sensing`, defaults
    :class:`WalkSensing`), the base rebuilt from the stance leg, through
    ``estimator`` ('none': the raw measurement; 'joint-kf'; 'srukf'); the
    noise is drawn from ``numpy.random.default_rng(seed)``. The record then
    holds the channels (true, measured, estimated, predicted) and the NEES
    of every sample, the summary their consistency.

    ``feedforward``: "sample" is eq. (33) as written, the computed torque
    at the sample for the plan's sample k; "midpoint" evaluates it at the
    state predicted for the middle of the hold, for the plan's middle (a
    sampled-data correction, see ``docs/walking.md``); the hold before an
    exchange, whose next sample is in other labels, uses "sample".

    ``scuff_height``: a swing sole planned at least this high (m) that
    touches the floor (MuJoCo: a contact force; welded plant: its lowest
    corner more than ``RigidWalkPlant.scuff_tolerance`` below the floor at
    some substep) is a scuff. Lower, next to lift-off and touch-down, such a
    touch is an early or late contact: counted as ``early_contacts``, with
    the welded plant's deepest penetration in ``max_swing_depth`` (it cannot
    stop a sole going through the floor).

    ``controller``: "ctc" (the whole-body computed torque alone), "t1flc" or
    "t2flc" (the paper's fuzzy trunk control on top, :mod:`t2biped.walk_trunk`)
    with ``preset`` (a name -- 'walk', 'calibrated', 'paper' -- a .toml path
    or a :class:`~t2biped.fuzzy.FuzzyPreset`), ``frame_map`` (None: the
    preset's own, see :func:`~t2biped.walk_trunk.walk_trunk`) and the rate
    limit ``max_trunk_rate`` (m/s) of the trunk target. The plan then
    carries the nominal lean (the CoM kept on the cart); the record gains
    ``trunk_target`` (world x, m), ``trunk_target_raw`` (before the rate
    limit), ``lean_ref`` (rad) and ``flc_inputs`` (hip, swing ankle from the
    stance ankle, m).

    ``torque_noise`` (helper B, the ``torque`` reading): a variance ((N m)^2, a number or one per joint): w added
    to the applied joint torque over every hold, drawn from the run's generator after the
    measurement. ``model_error``, ``payload``: the plant built from the perturbed robot of
    :func:`t2biped.robot.uncertainty.plant_params_for_seed` for ``seed``; the plan, the controller and the
    filters keep ``params``.
    """
    p = DEFAULT_PARAMS if params is None else params
    g = PreviewGaitParams() if gait is None else gait
    if plant not in ("mujoco", "rigid"):
        raise ValueError(f"plant must be 'mujoco' or 'rigid', got {plant!r}")
    if feedforward not in FEEDFORWARDS:
        raise ValueError(f"feedforward must be one of {FEEDFORWARDS}, got {feedforward!r}")
    if not (isinstance(scuff_height, (int, float)) and math.isfinite(scuff_height) and scuff_height >= 0):
        raise ValueError(f"scuff_height must be a finite number >= 0 (m), got {scuff_height!r}")
    trunk = walk_trunk(controller, preset, g, p, frame_map, max_rate=max_trunk_rate)
    plan = plan_preview_walk(g, p) if trunk is None else plan_preview_walk(g, p, lean=trunk.plan_lean)
    ctrl = WholeBodyController(p, gains)
    if plant == "mujoco":
        from .plants.mujoco_walk import MujocoWalkDriver as Driver
    else:
        from .plants.rigid_walk import RigidWalkPlant as Driver
    from .walk_readings import plant_robot  # (helper B: the model error's plant)
    pp = plant_robot(p, model_error, payload, seed)
    sim = Driver(pp, dt=g.sample_time, contact=contact) if plant == "mujoco" else Driver(pp, dt=g.sample_time)
    rng = np.random.default_rng(seed)  # the run's generator: measurement, then torque noise
    N = len(plan)
    out = {name: np.full(N, np.nan) for name in (
        "margin", "foot_pitch", "swing_clearance", "hull_margin", "trunk_pitch", "ground_fz")}
    out["zmp_true"] = np.full((N, 2), np.nan)
    out["cop"] = np.full((N, 2), np.nan)
    out["foot_cop"] = np.full((N, 2), np.nan)
    out["foot_margin"] = np.full((N, 2), np.nan)
    out["foot_fz"] = np.full((N, 2), np.nan)
    out["foot_pitches"] = np.full((N, 2), np.nan)
    out["tau"] = np.full((N, 6), np.nan)
    out["q"] = np.full((N, 9), np.nan)
    out["v"] = np.full((N, 9), np.nan)
    out["scuff"] = np.zeros(N, bool)
    out["early_contact"] = np.zeros(N, bool)
    out["swing_depth"] = np.zeros(N)
    out["step_index"] = plan.step_index.copy()
    out["t"] = plan.t.copy()
    out["closure"] = np.full(N, np.nan)
    if trunk is not None:
        control = WalkTrunkControl(trunk, plan, ctrl.model)
        for name in ("trunk_target", "trunk_target_raw", "lean_ref"):
            out[name] = np.full(N, np.nan)
        out["flc_inputs"] = np.full((N, 2), np.nan)
    exchanges: list[dict[str, float]] = []
    touchdowns: list[dict[str, Any]] = []
    touchdown_samples = set(int(i) for i in plan.touchdowns)
    sensed = measurement_noise is not None
    if sensed:
        sensors = WalkSensors(float(measurement_noise), WalkSensing() if sensing is None else sensing, rng)
        est = None
        h_ankle = p.ankle_height
        for name in ("chan_true", "chan_meas", "chan_est", "chan_prior"):
            out[name] = np.full((N, 2 * N_CHANNELS), np.nan)
        out["nees"] = np.full(N, np.nan)
        out["nees_prior"] = np.full(N, np.nan)
        out["nis"] = np.full(N, np.nan)
        a_cmd = np.zeros(N_CHANNELS)
    sim.reset(plan)
    fell, tipped, fall_time, cause = False, False, math.nan, ""
    k_done = 0
    started = time.process_time()
    for k in range(N):
        if sensed and k > 0:  # in the labels of sample k - 1, with the acceleration held over the hold
            est.predict(a_cmd, sensors.sensing.accel_std(bool(plan.phase[k - 1] == "double" or plan.exchange[k])))
        if plan.exchange[k] and k in touchdown_samples and hasattr(sim, "touchdown"):
            touchdowns.append(sim.touchdown())  # no double support: land, then pass the support at once
        if plan.exchange[k]:
            exchanges.append(sim.exchange())
            if sensed:
                est.relabel()
        if k > 0 and plan.contacts[k - 1, 1] and not plan.contacts[k, 1] and not plan.exchange[k] \
                and hasattr(sim, "lift_off"):
            sim.lift_off()
        if k in touchdown_samples and not plan.exchange[k] and hasattr(sim, "touchdown"):
            touchdowns.append(sim.touchdown())
        q_true, v_true = sim.state()
        if sensed:
            xc = channels_of_walker(q_true, v_true)
            y = sensors.measure(xc)
            if est is None:  # the planned initial state, where the plant starts
                sn = sensors.sensing
                q0 = np.concatenate([plan.base[0], plan.q[0]])
                v0 = np.concatenate([plan.base_d[0], plan.qd[0]])
                est = make_walk_estimator(estimator, sensors.R, channels_of_walker(q0, v0),  # (helper B)
                                          sn.initial_std ** 2 * np.eye(2 * N_CHANNELS), g.sample_time,
                                          sn.accel_std(False), q_variance=sn.filter_q, seed=seed)
            est.update(y)
            b = plan.base[k]
            ankle = (b[0] + h_ankle * math.sin(b[2]), b[1] + h_ankle * math.cos(b[2]))  # planned stance ankle
            q, v = walker_of_channels(est.x, ankle, h_ankle)
            out["chan_true"][k], out["chan_meas"][k], out["chan_est"][k] = xc, y, est.x
            out["chan_prior"][k] = est.x_prior
            out["nees"][k] = nees(xc, est.x, est.P)
            out["nees_prior"][k] = nees(xc, est.x_prior, est.P_prior)
            out["nis"][k] = nis(est.innovation, est.innovation_cov)
        else:
            q, v = q_true, v_true
        q_ref = np.concatenate([plan.base[k], plan.q[k]])
        if trunk is not None:  # the FLC's lean from the look-ahead (the plan's acceleration after an exchange)
            tc = control(k, q, v, None if (k == 0 or plan.exchange[k]) else ctrl.last_acceleration)
            q_ref[3:] = tc["q_ref"]
            out["trunk_target"][k], out["trunk_target_raw"][k] = tc["target"], tc["raw_target"]
            out["lean_ref"][k], out["flc_inputs"][k] = tc["lean"], tc["inputs"]
        v_ref = np.concatenate([plan.base_d[k], plan.qd[k]])
        a_ref = np.concatenate([plan.base_dd[k], plan.qdd[k]])
        contacts = plan.contacts[k]
        tau = ctrl(q, v, q_ref, v_ref, a_ref, contacts, float(plan.load_share[k]))
        if feedforward == "midpoint" and k + 1 < N and not plan.exchange[k + 1]:
            # sampled-data correction: the torque held over [k, k+1) is the
            # computed torque at the predicted middle of the hold, for the
            # plan's middle (mean of samples k and k+1): M(q), h(q, v) and the
            # plan change along the hold, which otherwise costs an O(T) error.
            T = g.sample_time
            a0 = ctrl.last_acceleration
            qm, vm = q + v * T / 2 + a0 * T * T / 8, v + a0 * T / 2
            q_next = plan.q[k + 1] if trunk is None else set_trunk_pitch(plan.q[k + 1],
                                                                         plan.trunk[k + 1, 2] + tc["dlean"])
            nxt = [np.concatenate([plan.base[k + 1], q_next]),
                   np.concatenate([plan.base_d[k + 1], plan.qd[k + 1]]),
                   np.concatenate([plan.base_dd[k + 1], plan.qdd[k + 1]])]
            mid = [(a + b) / 2 for a, b in zip((q_ref, v_ref, a_ref), nxt)]
            share = 0.5 * float(plan.load_share[k] + plan.load_share[k + 1]) if plan.contacts[k + 1, 1] \
                else float(plan.load_share[k])
            tau = ctrl(qm, vm, *mid, contacts, share)
        if sensed:
            a_cmd = channel_accel(ctrl.last_acceleration)
        tau_plant = tau if torque_noise is None else tau + np.sqrt(torque_noise) * rng.standard_normal(6)  # (helper B)
        rep = sim.step(tau_plant, contacts, float(plan.load_share[k]))
        k_done = k + 1
        out["tau"][k], out["q"][k], out["v"][k] = tau, q_true, v_true
        heel_toe = rep["soles"]  # (2, 2) [heel x, toe x] of [stance, swing]
        for i in (0, 1):
            out["foot_fz"][k, i] = rep["fz"][i]
            out["foot_cop"][k, i] = rep["cop"][i]
            out["foot_pitches"][k, i] = rep["pitch"][i]
            if rep["fz"][i] > 1e-6:
                out["foot_margin"][k, i] = _sole_margin(rep["cop"][i], *heel_toe[i])
        total = rep["total_cop"]
        out["zmp_true"][k] = (total, 0.0)
        out["cop"][k] = (total, 0.0)
        out["ground_fz"][k] = rep["fz"].sum()
        lo, hi = float(np.min(heel_toe[contacts, 0])), float(np.max(heel_toe[contacts, 1]))
        out["hull_margin"][k] = _sole_margin(total, lo, hi)
        out["margin"][k] = out["foot_margin"][k, 0] if not contacts[1] else out["hull_margin"][k]
        flat = [i for i in (0, 1) if contacts[i]]
        out["foot_pitch"][k] = max(abs(rep["pitch"][i]) for i in flat)
        out["trunk_pitch"][k] = rep["trunk_pitch"]
        out["closure"][k] = rep.get("closure", math.nan)
        out["swing_clearance"][k] = rep["swing_clearance"]
        if not contacts[1]:
            planned = plan.ankles[k, 1, 1] - p.ankle_height
            out["scuff"][k] = planned >= scuff_height and rep["swing_touch"]
            out["early_contact"][k] = planned < scuff_height and rep["swing_touch"]
            out["swing_depth"][k] = rep.get("swing_depth", 0.0)
        bad_foot = [i for i in flat if (rep["fz"][i] < -1e-9) or (out["foot_margin"][k, i] < 0)]
        if rep["fallen"] or (plant == "rigid" and bad_foot):
            fell = True
            tipped = bool(rep.get("tipped", True))
            fall_time = float(plan.t[k] + rep.get("fall_offset", 0.0))
            cause = rep.get("cause", "") or (f"foot {bad_foot} force < 0 or CoP outside its sole"
                                             if bad_foot else "fall")
            break
    cpu = time.process_time() - started
    for key, a in out.items():
        out[key] = a[:k_done]
    # A step counts once its swing foot has landed and the robot is still up
    # at the end of that double support (the next exchange, or the plan's end).
    survived = k_done - 1 if fell else N
    ends = [int(e) for e in np.flatnonzero(plan.exchange)] + [N]
    steps_walked = sum(1 for td in plan.touchdowns
                       if survived >= min(e for e in ends if e >= td + (0 if plan.exchange[td] else 1)))
    ss = plan.phase[:k_done] == "single"
    m = out["margin"]
    summary = {
        "plant": plant, "steps_planned": g.steps, "steps_walked": steps_walked,
        "fell": fell, "tipped": tipped, "fall_time": fall_time, "fall_cause": cause,
        "min_margin_single": float(np.nanmin(m[ss])) if ss.any() else math.nan,
        "min_margin": float(np.nanmin(m)) if m.size else math.nan,
        "mzsm": float(np.nanmean(m)) if m.size else math.nan,
        "min_foot_margin_double": float(np.nanmin(out["foot_margin"][~ss])) if (~ss).any() else math.nan,
        "max_flat_foot_pitch_deg": float(np.degrees(np.nanmax(out["foot_pitch"]))),
        "min_swing_clearance": float(np.nanmin(out["swing_clearance"][ss])) if ss.any() else math.nan,
        "scuffs": int(out["scuff"].sum()),
        "early_contacts": int(out["early_contact"].sum()),
        "max_swing_depth": float(out["swing_depth"].max()) if k_done else 0.0,
        "distance": float(plan.ankles[k_done - 1, :, 0].max()) if k_done else 0.0,
        "max_closure": float(np.nanmax(out["closure"])) if np.isfinite(out["closure"]).any() else math.nan,
        "cpu_seconds": cpu,
        "exchanges": exchanges,
        "touchdowns": touchdowns,
    }
    summary["controller"] = controller
    if trunk is not None:
        tt = out["trunk_target"]
        summary.update({"preset": getattr(preset, "name", preset), "max_trunk_rate": float(max_trunk_rate),
                        "max_trunk_step": float(np.max(np.abs(np.diff(tt)))) if tt.size > 1 else 0.0,
                        "max_abs_lean": float(np.max(np.abs(out["lean_ref"]))) if tt.size else math.nan})
    summary["speed"] = summary["distance"] / (g.steps * g.step_time) if not fell else math.nan
    if sensed:
        lo, hi = nees_band(2 * N_CHANNELS)
        e = out["nees"]
        summary.update({
            "estimator": estimator, "measurement_noise": float(measurement_noise), "seed": int(seed),
            "sensing": sensors.sensing.to_dict(), "nees_dim": 2 * N_CHANNELS, "nees_band": [lo, hi],
            "nees_mean": float(np.mean(e)) if e.size else math.nan,
            "nees_in_band": float(np.mean((e >= lo) & (e <= hi))) if e.size else math.nan,
            "nees_prior_mean": float(np.mean(out["nees_prior"][1:])) if e.size > 1 else math.nan,
            # the measurement is the 14 channels, so the NIS has dimension 14 and the same band
            "nis_dim": 2 * N_CHANNELS, "nis_band": [lo, hi],
            "nis_mean": float(np.mean(out["nis"])) if e.size else math.nan,
            "nis_in_band": float(np.mean((out["nis"] >= lo) & (out["nis"] <= hi))) if e.size else math.nan,
            "rms_error_angles": float(np.sqrt(np.mean((out["chan_est"][:, :N_CHANNELS]
                                                       - out["chan_true"][:, :N_CHANNELS]) ** 2))),
            "rms_error_rates": float(np.sqrt(np.mean((out["chan_est"][:, N_CHANNELS:]
                                                      - out["chan_true"][:, N_CHANNELS:]) ** 2))),
        })
    return WalkResult(plant, plan, out, summary)


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    return obj


def preview_record(config, seed: int = 0, preset: Any = None):
    """Run ``config`` (``gait_name='preview'``) and return a :class:`~t2biped.records.run_files.RunRecord`.

    The record keeps the run records' names: ``x_true`` (stance-model state,
    the labels of each sample), ``zmp_true`` and ``margin`` (the total CoP of
    the measured ground forces relative to the stance ankle, and its margin
    in the support polygon: the stance sole in single support, the hull of
    both soles in double support), ``cop`` (total CoP, world), ``foot_pitch``
    (the largest pitch of a foot planned flat, rad), ``swing_clearance``,
    ``step_index``, ``stance_ankle_x``; noise-free with estimator 'none',
    ``y_meas``, ``x_est``, ``x_prior`` are the true state and
    ``zmp_believed`` the true ZMP. Under noise (``config.preview_sensed``)
    ``y_meas``, ``x_est``, ``x_prior`` are the joints' measurement, estimate
    and prediction, and ``chan_true``, ``chan_meas``, ``chan_est``,
    ``chan_prior`` (the 14 channels of :mod:`t2biped.walk_sensing`: joints
    and trunk pitch, angles then rates), ``nees``, ``nees_prior`` and
    ``nis`` (the update's normalized innovation squared) are added. New arrays: ``foot_cop``, ``foot_fz``,
    ``foot_margin`` (each foot's own CoP, force and margin, [stance,
    swing]-labelled), ``hull_margin``, ``support`` (polygon relative to the
    stance ankle), ``contacts``, ``load_share``, ``phase`` (codes of
    :data:`PHASES`), ``zmp_ref``, ``closure``, ``scuff``, ``early_contact``,
    ``swing_depth``, ``q_walker``, ``v_walker``. ``meta['walk']`` holds the
    walk's summary (:func:`format_walk`). ``config.controller`` 't1flc' /
    't2flc' run the fuzzy trunk control with ``config.preset``, or with
    ``preset`` (an in-memory :class:`~t2biped.fuzzy.FuzzyPreset`, a tuner's)
    when given; the record then gains ``trunk_target``, ``lean_ref`` and
    ``flc_inputs``.
    """
    from .records.run_files import RunRecord
    from .records.metrics import run_metrics

    g = config.preview.replace(steps=int(config.gait.steps))
    sensed = config.preview_sensed
    from .walk_readings import walk_run_options  # (helper B: readings, model error, --filter-q VAR)
    r = walk_preview(g, config.plant, config.biped, measurement_noise=config.measurement_noise if sensed else None,
                     estimator=config.estimator, seed=seed, controller=config.controller,
                     preset=config.preset if preset is None else preset, **walk_run_options(config))
    a, plan = r.arrays, r.plan
    n = len(a["t"])
    x_st = a["q"][:, 0]
    x_true = np.concatenate([a["q"][:, 3:], a["v"][:, 3:]], axis=1)
    joints = [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]  # the channels' joint angles and rates
    y_meas, x_est, x_prior = ((a["chan_meas"][:, joints], a["chan_est"][:, joints], a["chan_prior"][:, joints])
                              if sensed else (x_true, x_true, x_true))
    x_ref = plan.x[:n]
    # no ground force at all (a fall in the air): no CoP; 0 there, with the margin -1
    zmp = np.nan_to_num(np.stack([a["zmp_true"][:, 0] - x_st, np.zeros(n)], axis=1), nan=0.0)
    p = r.plan.params
    lo = np.where(plan.contacts[:n, 1], np.minimum(0.0, plan.ankles[:n, 1, 0] - plan.base[:n, 0]), 0.0)
    hi = np.where(plan.contacts[:n, 1], np.maximum(0.0, plan.ankles[:n, 1, 0] - plan.base[:n, 0]), 0.0)
    phase = np.array([PHASES.index(ph) for ph in plan.phase[:n]])
    arrays = {
        "t": a["t"], "x_true": x_true, "y_meas": y_meas, "x_est": x_est, "x_prior": x_prior, "x_ref": x_ref,
        "tau": a["tau"], "zmp_true": zmp, "zmp_believed": zmp, "margin": np.nan_to_num(a["margin"], nan=-1.0),
        "cop": np.nan_to_num(a["cop"], nan=0.0), "foot_pitch": a["foot_pitch"],
        "swing_clearance": np.nan_to_num(a["swing_clearance"], nan=0.0),
        "step_index": np.maximum(a["step_index"], 0), "stance_ankle_x": x_st,
        "foot_cop": a["foot_cop"], "foot_fz": a["foot_fz"], "foot_margin": a["foot_margin"],
        "hull_margin": a["hull_margin"], "support": np.stack([lo - p.heel_length, hi + p.toe_length], 1),
        "contacts": plan.contacts[:n], "load_share": plan.load_share[:n], "phase": phase,
        "zmp_ref": plan.zmp_ref[:n] - plan.base[:n, 0], "closure": a["closure"], "scuff": a["scuff"],
        "early_contact": a["early_contact"], "swing_depth": a["swing_depth"], "q_walker": a["q"],
        "v_walker": a["v"], "trunk_pitch": a["trunk_pitch"],
    }
    for name in ("trunk_target", "trunk_target_raw", "lean_ref", "flc_inputs"):
        if name in a:
            arrays[name] = a[name]
    if sensed:
        for name in ("chan_true", "chan_meas", "chan_est", "chan_prior", "nees", "nees_prior", "nis"):
            arrays[name] = a[name]
    s = r.summary
    meta = {"heel_x": -p.heel_length, "toe_x": p.toe_length, "dt": g.sample_time, "plant": config.plant,
            "process_noise_on": config.process_noise_on, "gait_name": "preview",
            "physical_fall": bool(s["fell"]), "physical_fall_time": float(s["fall_time"]) if s["fell"] else -1.0,
            "stopped_at_tip": False, "steps": int(g.steps),
            "touchdown_samples": [int(k) for k in plan.touchdowns if k < n],
            "impact_energy_loss": [float(e["energy_lost"]) for e in s["touchdowns"]],
            "planned_samples": len(plan), "walk": _json_safe(s)}
    meta.update(run_metrics(arrays, meta["heel_x"], meta["toe_x"], meta))
    return RunRecord(arrays=arrays, config=config.to_dict(), seed=seed, meta=meta)


def format_walk(result) -> str:
    """A few lines summarizing a walk (a :class:`WalkResult` or the ``walk`` summary dict of a record)."""
    s = result.summary if isinstance(result, WalkResult) else result
    s = {k: (math.nan if v is None else v) for k, v in s.items()}
    lines = [f"plant {s['plant']}: walked {s['steps_walked']} of {s['steps_planned']} steps, "
             f"fell {'yes' if s['fell'] else 'no'}" + (f" at {s['fall_time']:.3f} s ({s['fall_cause']})"
                                                        if s["fell"] else ""),
             f"  min single-support CoP margin {s['min_margin_single']:.4f} m, min margin {s['min_margin']:.4f} m, "
             f"MZSM {s['mzsm']:.4f} m",
             f"  min own-CoP margin of a foot in double support {s['min_foot_margin_double']:.4f} m",
             f"  max pitch of a planned-flat foot {s['max_flat_foot_pitch_deg']:.3f} deg, "
             f"min swing clearance {s['min_swing_clearance']:.2e} m, scuffs {s['scuffs']}, "
             f"early/late swing contacts {s['early_contacts']} (deepest {s['max_swing_depth']:.1e} m)",
             f"  distance {s['distance']:.3f} m, speed {s['speed']:.4f} m/s, CPU {s['cpu_seconds']:.1f} s"]
    if "max_trunk_step" in s:
        lines.append(f"  trunk control {s['controller']} (preset {s['preset']}): largest lean {s['max_abs_lean']:.3f} rad, "
                     f"largest trunk-target step {s['max_trunk_step']:.2e} m per sample (limit "
                     f"{s['max_trunk_rate']:g} m/s)")
    if "nees_mean" in s:
        lo, hi = s["nees_band"]
        lines.append(f"  estimator {s['estimator']} (joint noise variance {s['measurement_noise']:g}, seed {s['seed']}): "
                     f"NEES mean {s['nees_mean']:.2f} (dimension {s['nees_dim']}), {100 * s['nees_in_band']:.1f} % "
                     f"of samples in the 95 % band [{lo:.2f}, {hi:.2f}]; rms error {s['rms_error_angles']:.2e} rad, "
                     f"{s['rms_error_rates']:.2e} rad/s")
        if "nis_mean" in s:
            lines.append(f"  NIS mean {s['nis_mean']:.2f} (dimension {s['nis_dim']}), {100 * s['nis_in_band']:.1f} % "
                         f"of samples in its 95 % band")
    if isinstance(s.get("filter_q_auto"), dict):
        lines.append("  " + format_choice(s["filter_q_auto"]).splitlines()[0])
    if math.isfinite(s.get("max_closure", math.nan)):
        lines.append(f"  max closure error of the double-support chain {s['max_closure']:.2e} m")
    ex = s.get("exchanges") or []
    if ex and "com_jump" in ex[0]:
        lines.append(f"  max world-CoM jump at an exchange {max(e['com_jump'] for e in ex):.2e} m")
    if ex and "closure_fix" in ex[0]:
        lines.append(f"  max closure correction at an exchange {max(e['closure_fix'] for e in ex):.2e} rad")
    td = s.get("touchdowns") or []
    if td:
        lines.append(f"  touch-downs: landing height {min(e['landing_height'] for e in td):+.2e} .. "
                     f"{max(e['landing_height'] for e in td):+.2e} m, pitch up to "
                     f"{max(abs(e['landing_pitch']) for e in td):.2e} rad; energy lost "
                     f"{min(e['energy_lost'] for e in td):.2e} .. {max(e['energy_lost'] for e in td):.2e} J; "
                     f"landing-foot speed after <= {max(e['landing_speed_after'] for e in td):.1e} m/s; "
                     f"pulling impulses {sum(not e['normal_impulses_ok'] for e in td)}")
    return "\n".join(lines)


def format_choice(choice: dict[str, Any]) -> str:
    """The grid and the choice of :func:`auto_walk_sensing`, a line per sigma_a."""
    lo, hi = choice.get("nis_mc_band", (math.nan, math.nan))
    if "channel_accel_std" in choice:  # per channel and hold class (helper B: t2biped.walk_consistency)
        def fmt(v):
            return "[" + ", ".join(f"{x:g}" for x in v) + "]"
        head = (f"--filter-q auto ({choice['criterion'].upper()}): sigma_a per channel (6 joints, trunk) single "
                f"{fmt(choice['channel_accel_std'])}, double {fmt(choice['channel_accel_std_double'])} rad/s^2; "
                f"training NEES mean {choice['nees_mean']:.2f}, {100 * choice['nees_in_band']:.1f} % in the 95 % "
                f"band, NIS mean {choice['nis_mean']:.2f}")
    else:
        head = (f"--filter-q auto ({choice.get('criterion', 'nis').upper()}): sigma_a = {choice['accel_std']:g} "
                f"rad/s^2 (mean NIS {choice['nis_mean']:.2f}, dimension {choice['dim']}; "
                f"{100 * choice['nis_mc_in_band']:.1f} % of samples with the training runs' mean NIS in "
                f"[{lo:.2f}, {hi:.2f}])")
    lines = [head + f", training seeds {choice.get('train_seeds')}",
             "  sigma_a  NIS-mean  NIS-MC-in-band  NEES-mean  NEES-in-band  walked"]
    for r in choice["table"]:
        lines.append(f"  {r['accel_std']:7.2f}  {r['nis_mean']:8.2f}  {r['nis_mc_in_band']:14.3f}  "
                     f"{r.get('nees_mean', math.nan):9.2f}  {r.get('nees_in_band', math.nan):12.3f}  "
                     f"{r.get('walked', '')}")
    return "\n".join(lines)
