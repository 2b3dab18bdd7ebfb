r"""Drive the preview-control walk (:mod:`t2biped.gaits.preview`) on a plant.

:func:`walk_preview` runs the plan at the paper's 25 ms zero-order hold
with the whole-body computed torque (:mod:`t2biped.control.whole_body`), contacts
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

from ..control.whole_body import WholeBodyGains
from ..gaits.preview import PreviewGaitParams, PreviewPlan
from ..records.metrics import run_metrics
from ..records.run_files import RunRecord
from ..robot.params import DEFAULT_PARAMS, BipedParams

# FEEDFORWARDS stays importable from here, where walk_preview's docstring names the choices
from ._steps import FEEDFORWARDS, WalkRun, check_walk_options, walk_summary  # noqa: F401
from .readings import walk_run_options
from .sensing import WalkSensing
from .trunk import MAX_TRUNK_RATE

__all__ = ["WalkResult", "walk_preview", "format_walk", "preview_record",
           "PHASES", "format_choice"]

#: Codes of the ``phase`` array of a preview-walk record.
PHASES = ("stand", "single", "double")


@dataclass
class WalkResult:
    """A preview walk on one plant: per-sample arrays (N = samples run) and a summary."""

    plant: str
    plan: PreviewPlan
    arrays: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)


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
    IMU of ``sensing`` (:mod:`t2biped.walk.sensing`, defaults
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
    "t2flc" (the paper's fuzzy trunk control on top, :mod:`t2biped.walk.trunk`)
    with ``preset`` (a name -- 'walk', 'calibrated', 'paper' -- a .toml path
    or a :class:`~t2biped.fuzzy.FuzzyPreset`), ``frame_map`` (None: the
    preset's own, see :func:`~t2biped.walk.trunk.walk_trunk`) and the rate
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
    check_walk_options(plant, feedforward, scuff_height)
    run = WalkRun.build(g, p, plant, gains, contact, feedforward, scuff_height, measurement_noise, sensing,
                        estimator, seed, controller, preset, frame_map, max_trunk_rate, torque_noise,
                        model_error, payload)
    started = time.process_time()
    for k in range(run.n):
        run.advance_to(k)
        q_true, v_true, q, v = run.estimate(k)
        tau = run.torque(k, q, v)
        rep = run.step(k, tau)
        run.record(k, rep, tau, q_true, v_true)
        if run.check_fall(k, rep):
            break
    cpu = time.process_time() - started
    run.trim()
    summary = walk_summary(run, cpu, controller, preset, max_trunk_rate, estimator, measurement_noise, seed)
    return WalkResult(plant, run.plan, run.out, summary)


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
    ``chan_prior`` (the 14 channels of :mod:`t2biped.walk.sensing`: joints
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

    g = config.preview.replace(steps=int(config.gait.steps))
    sensed = config.preview_sensed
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
    if "channel_accel_std" in choice:  # per channel and hold class (helper B: t2biped.walk.consistency)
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
