r"""The steps of one preview walk (:func:`t2biped.walk.loop.walk_preview`), each on its own.

:class:`WalkRun` holds what a walk sets up once (the plan, the plant, the
whole-body controller, the trunk control, the sensing and the record
arrays) and does one sample in named steps: :meth:`~WalkRun.advance_to`
(the filter's prediction and the plant's contact events), :meth:`~WalkRun.estimate`
(the true state, and under noise its measurement and estimate),
:meth:`~WalkRun.torque` (the computed torque held over the 25 ms hold),
:meth:`~WalkRun.plant_torque` (with the ``torque`` reading's noise),
:meth:`~WalkRun.record` (the sample's record writes) and :meth:`~WalkRun.check_fall`.
:func:`walk_summary` then sums the run up.

The order of the steps, and of the draws from the run's generator
(measurement, then torque noise), is the walk's: changing it changes the
records. Private: :mod:`t2biped.walk.loop` is the interface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.ik_box import set_trunk_pitch
from ..control.whole_body import WholeBodyController, WholeBodyGains
from ..gaits.preview import PreviewGaitParams, PreviewPlan, plan_preview_walk
from ..loop.registry import PLANT_KINDS, plant_kind, resolve
from ..robot.params import BipedParams
from .readings import plant_robot
from .sensing import (
    N_CHANNELS,
    WalkSensing,
    WalkSensors,
    channel_accel,
    channels_of_walker,
    make_walk_estimator,
    nees,
    nees_band,
    nis,
    walker_of_channels,
)
from .trunk import WalkTrunkControl, walk_trunk

#: Feed-forward choices of :func:`t2biped.walk.loop.walk_preview`.
FEEDFORWARDS = ("midpoint", "sample")

#: A foot carries load (its CoP is defined) above this normal force (N).
LOADED_FZ = 1e-6
#: A foot pulls on the floor below this normal force (N): a tip on the welded plant.
PULLING_FZ = -1e-9


def sole_margin(x: float, heel: float, toe: float) -> float:
    """Distance (m) of ``x`` to the nearer of ``heel`` and ``toe`` (world x, m); negative outside."""
    return float(min(x - heel, toe - x))


def check_walk_options(plant: str, feedforward: str, scuff_height: float) -> None:
    """Raise ValueError for a plant, feed-forward or scuff height (m) the walk does not take."""
    if plant not in PLANT_KINDS:
        raise ValueError(f"plant must be one of {', '.join(PLANT_KINDS)}, got {plant!r}")
    if feedforward not in FEEDFORWARDS:
        raise ValueError(f"feedforward must be one of {FEEDFORWARDS}, got {feedforward!r}")
    if not (isinstance(scuff_height, (int, float)) and math.isfinite(scuff_height) and scuff_height >= 0):
        raise ValueError(f"scuff_height must be a finite number >= 0 (m), got {scuff_height!r}")


def make_plant(plant: str, params: BipedParams, sample_time: float, contact, model_error: float,
               payload: float, seed: int):
    """The plant's driver at the hold ``sample_time`` (s), built from the robot under model error."""

    # resolved on use: MuJoCo and the welded plant are heavy, and a walk needs only one of them
    driver = resolve(plant_kind(plant).walk_factory)
    return driver.for_walk(plant_robot(params, model_error, payload, seed), sample_time, contact)


def new_record(n: int) -> dict[str, np.ndarray]:
    """The arrays every walk records, ``n`` samples, NaN (False, 0) until written."""
    out = {name: np.full(n, np.nan) for name in (
        "margin", "foot_pitch", "swing_clearance", "hull_margin", "trunk_pitch", "ground_fz")}
    for name in ("zmp_true", "cop", "foot_cop", "foot_margin", "foot_fz", "foot_pitches"):
        out[name] = np.full((n, 2), np.nan)
    out["tau"] = np.full((n, 6), np.nan)
    out["q"] = np.full((n, 9), np.nan)
    out["v"] = np.full((n, 9), np.nan)
    out["scuff"] = np.zeros(n, bool)
    out["early_contact"] = np.zeros(n, bool)
    out["swing_depth"] = np.zeros(n)
    return out


@dataclass
class WalkEstimation:
    """The noisy sensing of a walk and its filter: the 14 channels of :mod:`t2biped.walk.sensing`.

    The filter is built at the first measurement, on the plan's initial
    state (where the plant starts); ``a_cmd`` is the channels' commanded
    acceleration (rad/s^2) the prediction holds over the hold.
    """

    sensors: WalkSensors
    estimator: str
    seed: int
    ankle_height: float
    est: Any = None
    a_cmd: np.ndarray = field(default_factory=lambda: np.zeros(N_CHANNELS))

    @staticmethod
    def add_records(out: dict[str, np.ndarray], n: int) -> None:
        """Add the channel and consistency arrays (``n`` samples) to the record ``out``."""
        for name in ("chan_true", "chan_meas", "chan_est", "chan_prior"):
            out[name] = np.full((n, 2 * N_CHANNELS), np.nan)
        out["nees"] = np.full(n, np.nan)
        out["nees_prior"] = np.full(n, np.nan)
        out["nis"] = np.full(n, np.nan)

    def predict(self, plan: PreviewPlan, k: int) -> None:
        """Predict to sample ``k`` (>= 1) in the labels of sample k - 1, its hold's acceleration held."""
        double = bool(plan.phase[k - 1] == "double" or plan.exchange[k])
        self.est.predict(self.a_cmd, self.sensors.sensing.accel_std(double))

    def _start_filter(self, plan: PreviewPlan, sample_time: float) -> None:
        sn = self.sensors.sensing
        q0 = np.concatenate([plan.base[0], plan.q[0]])
        v0 = np.concatenate([plan.base_d[0], plan.qd[0]])
        self.est = make_walk_estimator(self.estimator, self.sensors.R, channels_of_walker(q0, v0),  # (helper B)
                                       sn.initial_std ** 2 * np.eye(2 * N_CHANNELS), sample_time,
                                       sn.accel_std(False), q_variance=sn.filter_q, seed=self.seed)

    def estimate(self, plan: PreviewPlan, sample_time: float, k: int, q_true: np.ndarray, v_true: np.ndarray,
                 out: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Measure the true walker state of sample ``k``, update the filter, record the channels and
        consistency; return the walker's estimated (q, v), the base rebuilt from the stance leg."""
        xc = channels_of_walker(q_true, v_true)
        y = self.sensors.measure(xc)  # the run generator's draw of this sample, before the torque noise
        if self.est is None:
            self._start_filter(plan, sample_time)
        est = self.est
        est.update(y)
        b = plan.base[k]
        h = self.ankle_height
        ankle = (b[0] + h * math.sin(b[2]), b[1] + h * math.cos(b[2]))  # planned stance ankle
        q, v = walker_of_channels(est.x, ankle, h)
        out["chan_true"][k], out["chan_meas"][k], out["chan_est"][k] = xc, y, est.x
        out["chan_prior"][k] = est.x_prior
        out["nees"][k] = nees(xc, est.x, est.P)
        out["nees_prior"][k] = nees(xc, est.x_prior, est.P_prior)
        out["nis"][k] = nis(est.innovation, est.innovation_cov)
        return q, v


@dataclass
class WalkRun:
    """One preview walk's set-up and running state; see the module's docstring for its steps."""

    plant: str
    gait: PreviewGaitParams
    params: BipedParams
    plan: PreviewPlan
    ctrl: WholeBodyController
    sim: Any
    rng: np.random.Generator
    out: dict[str, np.ndarray]
    trunk: Any = None
    control: WalkTrunkControl | None = None
    sensing: WalkEstimation | None = None
    feedforward: str = "midpoint"
    scuff_height: float = 1e-3
    torque_noise: Any = None
    exchanges: list[dict[str, float]] = field(default_factory=list)
    touchdowns: list[dict[str, Any]] = field(default_factory=list)
    touchdown_samples: set[int] = field(default_factory=set)
    k_done: int = 0
    fell: bool = False
    tipped: bool = False
    fall_time: float = math.nan
    cause: str = ""

    @classmethod
    def build(cls, g: PreviewGaitParams, p: BipedParams, plant: str, gains: WholeBodyGains | None, contact,
              feedforward: str, scuff_height: float, measurement_noise: float | None,
              sensing: WalkSensing | None, estimator: str, seed: int, controller: str, preset: Any, frame_map,
              max_trunk_rate: float, torque_noise, model_error: float, payload: float) -> "WalkRun":
        """Set up the plan, trunk control, controller, plant, generator, sensing and record arrays."""
        trunk = walk_trunk(controller, preset, g, p, frame_map, max_rate=max_trunk_rate)
        plan = plan_preview_walk(g, p) if trunk is None else plan_preview_walk(g, p, lean=trunk.plan_lean)
        ctrl = WholeBodyController(p, gains)
        sim = make_plant(plant, p, g.sample_time, contact, model_error, payload, seed)
        rng = np.random.default_rng(seed)  # the run's generator: measurement, then torque noise
        n = len(plan)
        out = new_record(n)
        out["step_index"] = plan.step_index.copy()
        out["t"] = plan.t.copy()
        out["closure"] = np.full(n, np.nan)
        run = cls(plant, g, p, plan, ctrl, sim, rng, out, trunk=trunk, feedforward=feedforward,
                  scuff_height=scuff_height, torque_noise=torque_noise,
                  touchdown_samples=set(int(i) for i in plan.touchdowns))
        if trunk is not None:
            run.control = WalkTrunkControl(trunk, plan, ctrl.model)
            for name in ("trunk_target", "trunk_target_raw", "lean_ref"):
                out[name] = np.full(n, np.nan)
            out["flc_inputs"] = np.full((n, 2), np.nan)
        if measurement_noise is not None:
            sensors = WalkSensors(float(measurement_noise), WalkSensing() if sensing is None else sensing, rng)
            run.sensing = WalkEstimation(sensors, estimator, seed, p.ankle_height)
            WalkEstimation.add_records(out, n)
        sim.reset(plan)
        return run

    @property
    def n(self) -> int:
        """Samples the plan has."""
        return len(self.plan)

    def advance_to(self, k: int) -> None:
        """Bring the filter and the plant's contacts to sample ``k``: the prediction over the last hold
        (in its labels), touch-down, the support exchange (and the filter's relabelling), lift-off."""
        plan, sim = self.plan, self.sim
        if self.sensing is not None and k > 0:
            self.sensing.predict(plan, k)
        if plan.exchange[k] and k in self.touchdown_samples and hasattr(sim, "touchdown"):
            self.touchdowns.append(sim.touchdown())  # no double support: land, then pass the support at once
        if plan.exchange[k]:
            self.exchanges.append(sim.exchange())
            if self.sensing is not None:
                self.sensing.est.relabel()
        if k > 0 and plan.contacts[k - 1, 1] and not plan.contacts[k, 1] and not plan.exchange[k] \
                and hasattr(sim, "lift_off"):
            sim.lift_off()
        if k in self.touchdown_samples and not plan.exchange[k] and hasattr(sim, "touchdown"):
            self.touchdowns.append(sim.touchdown())

    def estimate(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The plant's true (q, v) at sample ``k`` and the (q, v) fed back: the same noise-free, the
        estimate under noise."""
        q_true, v_true = self.sim.state()
        if self.sensing is None:
            return q_true, v_true, q_true, v_true
        q, v = self.sensing.estimate(self.plan, self.gait.sample_time, k, q_true, v_true, self.out)
        return q_true, v_true, q, v

    def _reference(self, k: int, q: np.ndarray, v: np.ndarray):
        """The walker's (q, v, a) reference at sample ``k`` and the trunk control's output (None without)."""
        plan, out = self.plan, self.out
        q_ref = np.concatenate([plan.base[k], plan.q[k]])
        tc = None
        if self.trunk is not None:  # the FLC's lean from the look-ahead (the plan's acceleration after an exchange)
            tc = self.control(k, q, v, None if (k == 0 or plan.exchange[k]) else self.ctrl.last_acceleration)
            q_ref[3:] = tc["q_ref"]
            out["trunk_target"][k], out["trunk_target_raw"][k] = tc["target"], tc["raw_target"]
            out["lean_ref"][k], out["flc_inputs"][k] = tc["lean"], tc["inputs"]
        v_ref = np.concatenate([plan.base_d[k], plan.qd[k]])
        a_ref = np.concatenate([plan.base_dd[k], plan.qdd[k]])
        return (q_ref, v_ref, a_ref), tc

    def _midpoint_torque(self, k: int, q: np.ndarray, v: np.ndarray, ref, tc, contacts) -> np.ndarray:
        """The computed torque (N m) at the state predicted for the middle of hold [k, k+1), for the
        plan's middle (mean of samples k and k + 1)."""
        # M(q), h(q, v) and the plan change along the hold, which otherwise costs an O(T) error
        plan, ctrl = self.plan, self.ctrl
        T = self.gait.sample_time
        a0 = ctrl.last_acceleration
        qm, vm = q + v * T / 2 + a0 * T * T / 8, v + a0 * T / 2
        q_next = plan.q[k + 1] if self.trunk is None else set_trunk_pitch(plan.q[k + 1],
                                                                          plan.trunk[k + 1, 2] + tc["dlean"])
        nxt = [np.concatenate([plan.base[k + 1], q_next]),
               np.concatenate([plan.base_d[k + 1], plan.qd[k + 1]]),
               np.concatenate([plan.base_dd[k + 1], plan.qdd[k + 1]])]
        mid = [(a + b) / 2 for a, b in zip(ref, nxt)]
        share = 0.5 * float(plan.load_share[k] + plan.load_share[k + 1]) if plan.contacts[k + 1, 1] \
            else float(plan.load_share[k])
        return ctrl(qm, vm, *mid, contacts, share)

    def torque(self, k: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The joint torque (N m, (6,)) held over the hold of sample ``k`` from the fed-back (q, v)."""
        plan = self.plan
        ref, tc = self._reference(k, q, v)
        contacts = plan.contacts[k]
        tau = self.ctrl(q, v, *ref, contacts, float(plan.load_share[k]))
        # the hold before an exchange ends in other labels: the sample's torque there
        if self.feedforward == "midpoint" and k + 1 < self.n and not plan.exchange[k + 1]:
            tau = self._midpoint_torque(k, q, v, ref, tc, contacts)
        if self.sensing is not None:
            self.sensing.a_cmd = channel_accel(self.ctrl.last_acceleration)
        return tau

    def plant_torque(self, tau: np.ndarray) -> np.ndarray:
        """The torque the plant gets (N m): ``tau`` plus the ``torque`` reading's noise, if any."""
        if self.torque_noise is None:
            return tau
        return tau + np.sqrt(self.torque_noise) * self.rng.standard_normal(6)  # (helper B)

    def step(self, k: int, tau: np.ndarray) -> dict[str, Any]:
        """Hold the plant torque of ``tau`` over sample ``k``'s hold; the plant's report."""
        rep = self.sim.step(self.plant_torque(tau), self.plan.contacts[k], float(self.plan.load_share[k]))
        self.k_done = k + 1
        return rep

    def record(self, k: int, rep: dict[str, Any], tau: np.ndarray, q_true: np.ndarray, v_true: np.ndarray) -> None:
        """Write sample ``k``'s record: torque, true state, ground forces and margins, pitches, swing."""
        out = self.out
        out["tau"][k], out["q"][k], out["v"][k] = tau, q_true, v_true
        self._record_ground(k, rep)
        contacts = self.plan.contacts[k]
        out["foot_pitch"][k] = max(abs(rep["pitch"][i]) for i in (0, 1) if contacts[i])
        out["trunk_pitch"][k] = rep["trunk_pitch"]
        out["closure"][k] = rep.get("closure", math.nan)
        out["swing_clearance"][k] = rep["swing_clearance"]
        if not contacts[1]:
            self._record_swing(k, rep)

    def _record_ground(self, k: int, rep: dict[str, Any]) -> None:
        """Each foot's force, CoP, pitch and own margin; the total CoP and its margin in the support."""
        out, contacts = self.out, self.plan.contacts[k]
        heel_toe = rep["soles"]  # (2, 2) [heel x, toe x] of [stance, swing]
        for i in (0, 1):
            out["foot_fz"][k, i] = rep["fz"][i]
            out["foot_cop"][k, i] = rep["cop"][i]
            out["foot_pitches"][k, i] = rep["pitch"][i]
            if rep["fz"][i] > LOADED_FZ:
                out["foot_margin"][k, i] = sole_margin(rep["cop"][i], *heel_toe[i])
        total = rep["total_cop"]
        out["zmp_true"][k] = (total, 0.0)
        out["cop"][k] = (total, 0.0)
        out["ground_fz"][k] = rep["fz"].sum()
        lo, hi = float(np.min(heel_toe[contacts, 0])), float(np.max(heel_toe[contacts, 1]))
        out["hull_margin"][k] = sole_margin(total, lo, hi)
        out["margin"][k] = out["foot_margin"][k, 0] if not contacts[1] else out["hull_margin"][k]

    def _record_swing(self, k: int, rep: dict[str, Any]) -> None:
        """A swing sole's touch of the floor: a scuff when planned high, else an early or late contact."""
        out = self.out
        planned = self.plan.ankles[k, 1, 1] - self.params.ankle_height
        out["scuff"][k] = planned >= self.scuff_height and rep["swing_touch"]
        out["early_contact"][k] = planned < self.scuff_height and rep["swing_touch"]
        out["swing_depth"][k] = rep.get("swing_depth", 0.0)

    def check_fall(self, k: int, rep: dict[str, Any]) -> bool:
        """Whether sample ``k``'s hold ended in a fall (then its time and cause are kept)."""
        contacts = self.plan.contacts[k]
        flat = [i for i in (0, 1) if contacts[i]]
        bad_foot = [i for i in flat if (rep["fz"][i] < PULLING_FZ) or (self.out["foot_margin"][k, i] < 0)]
        # the welded plant cannot tip by itself: a pulling foot or a CoP off its sole is its tip
        if not (rep["fallen"] or (plant_kind(self.plant).tip_is_fall and bad_foot)):
            return False
        self.fell = True
        self.tipped = bool(rep.get("tipped", True))
        self.fall_time = float(self.plan.t[k] + rep.get("fall_offset", 0.0))
        self.cause = rep.get("cause", "") or (f"foot {bad_foot} force < 0 or CoP outside its sole"
                                              if bad_foot else "fall")
        return True

    def trim(self) -> None:
        """Cut the record to the samples run."""
        for key, a in self.out.items():
            self.out[key] = a[:self.k_done]


def steps_walked(plan: PreviewPlan, k_done: int, fell: bool) -> int:
    """The steps walked: a step counts once its swing foot has landed and the robot is still up at the
    end of that double support (the next exchange, or the plan's end)."""
    n = len(plan)
    survived = k_done - 1 if fell else n
    ends = [int(e) for e in np.flatnonzero(plan.exchange)] + [n]
    return sum(1 for td in plan.touchdowns
               if survived >= min(e for e in ends if e >= td + (0 if plan.exchange[td] else 1)))


def _nan_reduce(reduce, values: np.ndarray) -> float:
    """``reduce`` (np.nanmin, np.nanmax, np.nanmean) over the finite entries, NaN when there are none
    (a walk that fell before any such sample), without numpy's all-NaN warning."""
    values = np.asarray(values, float)
    return float(reduce(values)) if np.isfinite(values).any() else math.nan


def walk_summary(run: WalkRun, cpu: float, controller: str, preset: Any, max_trunk_rate: float,
                 estimator: str, measurement_noise: float | None, seed: int) -> dict[str, Any]:
    """The walk's summary: steps, fall, margins (m), pitch (deg), swing, distance (m), speed (m/s),
    CPU (s), the trunk control's and the estimator's figures."""
    out, plan, g, k_done = run.out, run.plan, run.gait, run.k_done
    ss = plan.phase[:k_done] == "single"
    m = out["margin"]
    summary = {
        "plant": run.plant, "steps_planned": g.steps, "steps_walked": steps_walked(plan, k_done, run.fell),
        "fell": run.fell, "tipped": run.tipped, "fall_time": run.fall_time, "fall_cause": run.cause,
        "min_margin_single": _nan_reduce(np.nanmin, m[ss]),
        "min_margin": _nan_reduce(np.nanmin, m),
        "mzsm": _nan_reduce(np.nanmean, m),
        "min_foot_margin_double": _nan_reduce(np.nanmin, out["foot_margin"][~ss]),
        "max_flat_foot_pitch_deg": float(np.degrees(_nan_reduce(np.nanmax, out["foot_pitch"]))),
        "min_swing_clearance": _nan_reduce(np.nanmin, out["swing_clearance"][ss]),
        "scuffs": int(out["scuff"].sum()),
        "early_contacts": int(out["early_contact"].sum()),
        "max_swing_depth": float(out["swing_depth"].max()) if k_done else 0.0,
        "distance": float(plan.ankles[k_done - 1, :, 0].max()) if k_done else 0.0,
        "max_closure": _nan_reduce(np.nanmax, out["closure"]),
        "cpu_seconds": cpu,
        "exchanges": run.exchanges,
        "touchdowns": run.touchdowns,
    }
    summary["controller"] = controller
    if run.trunk is not None:
        summary.update(_trunk_summary(out, preset, max_trunk_rate))
    summary["speed"] = summary["distance"] / (g.steps * g.step_time) if not run.fell else math.nan
    if run.sensing is not None:
        summary.update(_sensing_summary(out, run.sensing.sensors, estimator, measurement_noise, seed))
    return summary


def _trunk_summary(out: dict[str, np.ndarray], preset: Any, max_trunk_rate: float) -> dict[str, Any]:
    """The trunk control's preset, rate limit (m/s), largest target step (m) and lean (rad)."""
    tt = out["trunk_target"]
    return {"preset": getattr(preset, "name", preset), "max_trunk_rate": float(max_trunk_rate),
            "max_trunk_step": float(np.max(np.abs(np.diff(tt)))) if tt.size > 1 else 0.0,
            "max_abs_lean": float(np.max(np.abs(out["lean_ref"]))) if tt.size else math.nan}


def _sensing_summary(out: dict[str, np.ndarray], sensors: WalkSensors, estimator: str,
                     measurement_noise: float, seed: int) -> dict[str, Any]:
    """The estimator's consistency (NEES, NIS and their 95 % band) and rms errors (rad, rad/s)."""
    lo, hi = nees_band(2 * N_CHANNELS)
    e = out["nees"]
    return {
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
    }
