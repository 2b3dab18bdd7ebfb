"""The stages of the paper's Figure 2, each one call on the whole batch: ``stage(k, state)``.

In a sample k, in order (:data:`t2biped.loop.simulate` builds the list once):

1. :class:`Measure`: y(k) = x(k) + v(k).
2. :class:`Estimate`: the estimator's update with y(k) -> x^(k|k).
3. :class:`LookAhead`: the prediction of the next sample from the newest
   estimate with the torque still held, x^-(k+1) = f(x^(k|k), tau(k-1))
   (across the support exchange where the next sample starts a step);
   without an estimator, y(k).
4. :class:`TrunkTarget`: FK of that state -> hip and swing-ankle x -> fuzzy
   controller -> trunk-centroid target -> IK box: the trunk lean.
5. :class:`JointReference`: the planned legs with that lean.
6. :class:`JointControl`: computed torque (eq. 33) or PID on x^(k|k) -> tau(k).
7. :class:`PlantStep` (:mod:`t2biped.loop.plant_stage`): hold tau(k) over T -> x(k+1); the true ZMP, the margin
   and the fall checks of sample k.

Then, unless k was the last sample, the passage to the next one:

8. :class:`Predict`: the estimator's time update with tau(k).
9. :class:`Disturb`: under the ``state`` reading, w(k) added to x(k+1).
10. :class:`Exchange`: at a touch-down, the support passes to the other leg
    (plant, estimators, PID).
11. :class:`CheckPlant`: a plant state gone NaN or inf fails its run.

Every stage takes its parts as constructor arguments (the plant, the
estimator bank, the fuzzy compensator, the plan), so a timed estimator or
another plant is a different argument, not a patched module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from ..control.ik_box import trunk_com_height
from ..control.joint import _computed_torque_unchecked, _triangles
from ..control.trunk import TrunkCompensator
from ..fuzzy import exact_batch
from ..gaits.paper_step import set_trunk_pitch, trunk_reference
from .estimators import EstimatorBank
from .plant_stage import PlantStep, _checked_once, believed_zmp, flat_foot_zmp
from .state import BatchState

__all__ = ["Measure", "Estimate", "LookAhead", "TrunkTarget", "JointReference", "JointControl", "PlantStep",
           "Predict", "Disturb", "Exchange", "CheckPlant", "flat_foot_zmp", "believed_zmp"]


@dataclass
class Measure:
    """y(k) = x(k) + v(k); the sample's true state and measurement into the records."""

    plant: Any
    V: np.ndarray
    """(B, N, 12) measurement noise, drawn up front from each run's seed."""

    def __call__(self, k: int, state: BatchState) -> None:
        idx = state.refresh()
        state.X = X = self.plant.x
        state.Y = X + self.V[:, k]
        rec = state.rec
        rec["x_true"][idx, k] = X[idx]
        rec["stance_ankle_x"][idx, k] = state.stance_x[idx]
        rec["y_meas"][idx, k] = state.Y[idx]
        rec["x_prior"][idx, k] = state.x_prior[idx]
        state.belief = state.Y.copy()


@dataclass
class Estimate:
    """The estimator's measurement update: x^(k|k) (y(k) itself without an estimator)."""

    bank: EstimatorBank

    def __call__(self, k: int, state: BatchState) -> None:
        self.bank.update(state, state.Y, k)
        idx = state.refresh()
        state.rec["x_est"][idx, k] = state.belief[idx]


@dataclass
class LookAhead:
    """The state the trunk controller reads: the estimator's prediction of sample k+1.

    A mean-only evaluation of the process model from x^(k|k) with tau(k-1)
    still held; the filter's own time update (:class:`Predict`) uses the
    torque actually applied. Without an estimator: y(k), for sample k.
    """

    process: Callable[[np.ndarray, np.ndarray], np.ndarray] | None
    exchanges: frozenset
    impact: Callable[[np.ndarray], np.ndarray]
    n_samples: int

    def __call__(self, k: int, state: BatchState) -> None:
        idx = state.idx
        if self.process is not None and idx.size:
            source = state.belief.copy()
            source[idx] = self.process(state.belief[idx], state.tau_prev[idx])
            if k + 1 in self.exchanges:  # the sample predicted starts a new step: predict across it
                for b in idx[np.isfinite(source[idx]).all(axis=1)]:
                    source[b] = self.impact(source[b])
            for b in idx[~np.isfinite(source[idx]).all(axis=1)]:
                state.fail(b, f"sample {k}: the estimator's prediction diverged (NaN or inf)")
            idx = state.refresh()
            state.source, state.target_sample = source, min(k + 1, self.n_samples - 1)
        else:
            state.source, state.target_sample = state.Y, k
        state.rec["x_lookahead"][idx, k] = state.source[idx]


def _scalar_compensator(flc: Any) -> Callable[[float, float], float] | None:
    """A :class:`~t2biped.control.trunk.TrunkCompensator`'s map on Python floats, bypassing its
    0-d array wrapping: the same three double additions around the FLC's own scalar path
    (bit for bit, ~5 us less a call); None for any other compensator (called as given)."""

    if type(flc) is not TrunkCompensator:
        return None
    inner, fm = flc.flc, flc.frame_map
    hip, ankle, trunk = float(fm.hip_shift), float(fm.ankle_shift), float(fm.trunk_shift)
    return lambda x_hip, x_ankle: inner(float(x_hip) + hip, float(x_ankle) + ankle) + trunk


#: Fewest runs for which the batch inference pays, measured on the loop's own inputs (best of 7): at
#: 16 / 31 runs a T2FLC batch call took 482 / 575 us against 533 / 943 us of scalar calls, a T1FLC
#: 102 / 124 against 196 / 396 us. The two give the same numbers.
_BATCH_FLC_MIN = 16


def _batch_compensator(flc: Any) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
    """:func:`_scalar_compensator`'s map for the whole batch at once, the same numbers run by run
    (:mod:`t2biped.fuzzy.exact_batch`); None where that module does not reproduce the FLC's
    scalar path (another type reduction, another compensator): those are called run by run."""
    if type(flc) is not TrunkCompensator or not exact_batch.supports(flc.flc):
        return None
    inner, fm = flc.flc, flc.frame_map
    hip, ankle, trunk = float(fm.hip_shift), float(fm.ankle_shift), float(fm.trunk_shift)
    return lambda x_hip, x_ankle: exact_batch.many(inner, x_hip + hip, x_ankle + ankle) + trunk


@dataclass
class TrunkTarget:
    """Fuzzy trunk control: FK of the look-ahead -> (hip x, swing-ankle x) -> trunk target -> lean.

    The IK box leans the trunk about the planned hip of the sample the
    target is for: about the hip it read instead, the hip's estimation
    error would enter the lean undamped (measured: 2-5 cm less margin under
    the paper's noise).
    """

    flc: Callable[[float, float], float]
    model: pin.Model
    data: pin.Data
    plan: Any
    params: Any
    max_lean: float

    _ids: tuple = field(init=False, repr=False)
    _scalar: Any = field(init=False, repr=False)
    _batch: Any = field(init=False, repr=False)
    _lean_box: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _checked_once(self.model, self.data)
        trunk_reference(0.0, 0.0, self.params, max_lean=self.max_lean)  # its checks of the settings, once
        self._lean_box = (trunk_com_height(self.params), math.sin(self.max_lean))
        self._ids = (self.model.getJointId("stance_hip"), self.model.getFrameId("swing_ankle"))
        self._scalar = _scalar_compensator(self.flc)
        self._batch = _batch_compensator(self.flc)

    def __call__(self, k: int, state: BatchState) -> None:
        idx = state.idx
        if not idx.size:
            return
        model, data = self.model, self.data
        hip, ankle = self._ids
        inputs = np.empty((idx.size, 2))
        for i, b in enumerate(idx):
            # the two landmarks the FLC reads (t2biped.robot.model.landmarks "hip" and "swing_ankle"):
            # the joint placements and the one frame, the same numbers as all frames' FK
            pin.forwardKinematics(model, data, state.source[b, :6])
            pin.updateFramePlacement(model, data, ankle)
            inputs[i] = data.oMi[hip].translation[0], data.oMf[ankle].translation[0]
        state.flc_inputs[idx, k] = inputs
        # The scalar inference's own operations, for the batch at once (fuzzy.exact_batch), or one
        # scalar call per run; not the FLC's batched path: its matrix products round differently
        # with the batch size (1e-17), and the closed loop would carry that into a run's numbers
        # (the particle filter's resampling turns 1e-17 into 1e-8). Either way a run is the same
        # alone and in any batch.
        if self._batch is not None and idx.size >= _BATCH_FLC_MIN:
            state.trunk_target[idx, k] = self._batch(inputs[:, 0], inputs[:, 1])
        else:
            flc = self._scalar or self.flc
            for i, b in enumerate(idx):
                state.trunk_target[b, k] = float(flc(inputs[i, 0], inputs[i, 1]))
        # trunk_reference's arithmetic (its checks made once, in __post_init__): the same numbers
        l_c, limit = self._lean_box
        x_tc, x_h = state.trunk_target[idx, k], self.plan.hip[state.target_sample, 0]
        state.lean[idx, k] = np.arcsin(np.clip((x_tc - x_h) / l_c, -limit, limit))


@dataclass
class JointReference:
    """The planned joint angles of sample k with the trunk at its lean."""

    plan: Any

    def __call__(self, k: int, state: BatchState) -> None:
        idx = state.idx
        state.q_ref = set_trunk_pitch(np.repeat(self.plan.q[k][None], state.n_runs, axis=0), state.lean[:, k])
        state.rec["x_ref"][idx, k, :6], state.rec["x_ref"][idx, k, 6:] = state.q_ref[idx], self.plan.qd[k]
        state.rec["qdd_ref"][idx, k] = self.plan.qdd[k]


@dataclass
class JointControl:
    """tau(k) from the estimate: computed torque (eq. 33), or each run's PID."""

    model: pin.Model
    data: pin.Data
    plan: Any
    gains: Any
    tau_ff: np.ndarray
    pid_feedforward: bool
    _consts: tuple = field(init=False, repr=False)
    _pool: Any = field(init=False, repr=False)
    _lower: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _checked_once(self.model, self.data)
        self._consts = (float(self.gains.kp), float(self.gains.kv), _triangles(self.model.nv),
                        np.zeros(self.model.nv))
        self._lower = np.tril_indices(self.model.nv, -1)
        self._pool = pin.ModelPool(self.model, 1) if hasattr(pin, "rneaInParallel") else None

    def __call__(self, k: int, state: BatchState) -> None:
        idx, belief, plan = state.idx, state.belief, self.plan
        kp, kv, triangles, zeros = self._consts
        tau = np.zeros((state.n_runs, 6))
        qd_k, qdd_k = plan.qd[k], plan.qdd[k]
        ctc = []
        for b in idx:
            pid = state.runs[b].pid
            if pid is not None:
                ff = self.tau_ff[k] if self.pid_feedforward else 0.0
                tau[b] = pid._unchecked(belief[b, :6], belief[b, 6:], state.q_ref[b], qd_k, ff)
            else:
                ctc.append(b)
        if ctc and self._pool is not None:
            self._computed_torque(np.array(ctc), belief, state.q_ref, qd_k, qdd_k, tau)
        else:
            for b in ctc:
                tau[b] = _computed_torque_unchecked(self.model, self.data, belief[b, :6], belief[b, 6:],
                                                    state.q_ref[b], qd_k, qdd_k, kp, kv, triangles, zeros)
        state.rec["tau"][idx, k] = tau[idx]
        state.tau = state.tau_prev = tau

    def _computed_torque(self, runs: np.ndarray, belief: np.ndarray, q_ref: np.ndarray, qd_k: np.ndarray,
                         qdd_k: np.ndarray, tau: np.ndarray) -> None:
        """Eq. (33) for the computed-torque runs at once, the same numbers as one run at a time:
        the commanded accelerations elementwise over the batch, h = RNEA(q, qd, 0) by one
        ``pin.rneaInParallel`` (equal to ``pin.rnea`` per state, bit for bit), M by CRBA and
        M a_cmd per run (a matrix product's rounding may depend on the batch shape)."""
        kp, kv, _, _ = self._consts
        q, v = np.ascontiguousarray(belief[runs, :6]), np.ascontiguousarray(belief[runs, 6:])
        a_cmd = qdd_k + kv * (qd_k - v) + kp * (q_ref[runs] - q)
        h = np.empty((runs.size, 6))
        pin.rneaInParallel(1, self._pool, q.T, v.T, np.zeros((6, runs.size)), h.T)
        lower = self._lower
        model, data = self.model, self.data
        for i, b in enumerate(runs):
            M = pin.crba(model, data, q[i])  # its upper triangle; the lower one copied from it (the
            M[lower] = M.T[lower]            # values np.triu's symmetrization gives, at half its cost)
            tau[b] = M @ a_cmd[i] + h[i]


@dataclass
class Predict:
    """The estimator's time update with the torque applied: x^-(k+1|k) (y(k) without one)."""

    bank: EstimatorBank | None

    def __call__(self, k: int, state: BatchState) -> None:
        if self.bank is not None:
            self.bank.predict(state, state.tau, k)
        else:
            state.x_prior[state.idx] = state.Y[state.idx]  # no estimator: the last measurement is all it knows
        state.refresh()


@dataclass
class Disturb:
    """The ``state`` reading: w(k) added to the true x(k+1) (the paper's equation read literally)."""

    plant: Any
    w_state: np.ndarray
    """(B, N, 12) the state noise of each sample."""

    def __call__(self, k: int, state: BatchState) -> None:
        self.plant.kick(np.where(state.active[:, None], self.w_state[:, k], 0.0))


@dataclass
class Exchange:
    """Touch-down after sample k: the plant's exchange, then the estimators and each run's PID."""

    plant: Any
    bank: EstimatorBank
    exchanges: frozenset
    impact: Callable[[np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray], np.ndarray]

    def __call__(self, k: int, state: BatchState) -> None:
        if k + 1 not in self.exchanges or not state.idx.size:
            return
        ex = self.plant.exchange(state.active)
        for b in np.flatnonzero(state.active):
            run = state.runs[b]
            # NaN (a contact plant: the contacts did the impact) is stored as None in JSON
            run.energy_lost.append(None if np.isnan(ex.energy_lost[b]) else float(ex.energy_lost[b]))
            run.qd_jump.append(None if np.isnan(ex.qd_jump[b]).any() else [float(v) for v in ex.qd_jump[b]])
            run.landing.append([float(ex.landing_height[b]), float(ex.landing_pitch[b])])
            if ex.pull_impulse is not None:
                run.pull_impulse.append([float(v) for v in ex.pull_impulse[b]])
            state.stance_x[b] = ex.stance_x[b]
            if run.pid is not None:
                run.pid.reset()  # the integral's joints change roles with the legs
        self.bank.relabel(state, k, self.impact, self.jacobian)


@dataclass
class CheckPlant:
    """A plant state gone NaN or inf fails its run (the runs of the passage, before an exchange)."""

    plant: Any

    def __call__(self, k: int, state: BatchState) -> None:
        idx = state.idx
        # one finiteness test over the batch; the runs that fail it, in order
        for b in idx[~np.isfinite(self.plant.x[idx]).all(axis=1)]:
            state.fail(b, f"sample {k + 1}: the plant state diverged (NaN or inf)")
