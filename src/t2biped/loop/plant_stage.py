"""The plant stage of the paper's Figure 2 (:class:`PlantStep`, stage 7 of :mod:`t2biped.loop.stages`)
and the welded model's ZMP it records: the true ZMP where the plant measures none, the believed ZMP.

Hold tau(k) over T, then the sample's true and believed ZMPs, the swing sole's clearance and the
falls, for the whole batch; what is only recorded (never fed back) is computed for the batch at
once (:mod:`t2biped.robot.ground_batch`, :mod:`t2biped.robot.frames_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import ParameterError
from ..robot.frames_batch import FramePositions
from ..robot.ground_batch import GroundWrenchBatch
from ..robot.model import _total_com_unchecked, check_data, total_com
from ..robot.zmp import _ground_wrench_unchecked, _wrench_constants, ground_point, ground_wrench, margin
from .state import BatchState

__all__ = ["PlantStep", "flat_foot_zmp", "believed_zmp"]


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


def _flat_foot_zmp_unchecked(model: pin.Model, data: pin.Data, state: np.ndarray, acceleration: np.ndarray,
                             constants: tuple[float, ...]) -> tuple[np.ndarray, bool]:
    """:func:`flat_foot_zmp` without the input checks (the stages check ``data`` once when built)."""
    q, v = state[:6], state[6:]
    point = ground_point(*_ground_wrench_unchecked(model, data, q, v, acceleration, constants))
    if point is not None:
        return point, True
    return _total_com_unchecked(model, data, q)[1][:2], False


def _checked_once(model: pin.Model, data: pin.Data) -> tuple[float, ...]:
    """Check ``data`` against ``model`` where a stage is built (its hot path does not); returns
    the model's gravity and static-body wrench (:func:`~t2biped.robot.zmp._wrench_constants`)."""
    check_data(model, data)
    return _wrench_constants(model)


@dataclass
class PlantStep:
    """Hold tau(k) (plus the torque disturbance) over T: x(k+1), the true ZMP and the falls of sample k.

    The true ZMP is the plant's own where it measures one (a contact plant:
    the CoP), else the welded model's from the true state and acceleration.
    A physical fall stops the run; with ``stop_at_tip``, on a plant whose
    tip is a fall (:attr:`~t2biped.loop.registry.PlantKind.tip_is_fall`), so
    does a true ZMP off the sole.
    """

    plant: Any
    model: pin.Model
    data: pin.Data
    tau_dist: np.ndarray
    """(B, N, 6) the torque disturbance of the ``torque`` reading (zeros otherwise)."""
    t: np.ndarray
    support: np.ndarray
    """(N, 2) the plan's support polygon per sample (m, stance frame): a true ZMP off it is a tip."""
    stop_at_tip: bool
    _consts: tuple = field(init=False, repr=False)
    pool: Any = field(init=False, repr=False)
    """The ``pin.ModelPool`` of the believed ZMP's batched ABA (None: ``pin.aba`` per run)."""

    _wrench: Any = field(init=False, repr=False)
    _sole: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._consts = (_checked_once(self.model, self.data),
                        self.model.getFrameId("swing_heel"), self.model.getFrameId("swing_toe"))
        self.pool = pin.ModelPool(self.model, 1) if hasattr(pin, "abaInParallel") else None
        self._wrench = GroundWrenchBatch(self.model) if GroundWrenchBatch.available else None
        try:
            self._sole = FramePositions(self.model, ["swing_heel", "swing_toe"])
        except ParameterError:  # another kind of joint on the way: Pinocchio's FK per run
            self._sole = None

    def __call__(self, k: int, state: BatchState) -> None:
        idx, rec = state.idx, state.rec
        step = self.plant.step(state.tau + self.tau_dist[:, k], state.active)
        for name, value in (("a_true", step.acceleration), ("cop", step.cop),
                            ("ground_force", step.ground_force), ("foot_pose", step.foot_pose),
                            ("heel_contact", step.heel_contact), ("toe_contact", step.toe_contact)):
            rec[name][idx, k] = value[idx]
        rec["swing_clearance"][idx, k] = self._clearance(state.X[idx])
        if step.support is not None:  # measured by the plant (a contact plant)
            measured = idx[np.isfinite(step.support[idx]).all(axis=1)]
            rec["support"][measured, k] = step.support[measured]
        rec["zmp_true"][idx, k] = self._true_zmp(state.X, step, idx)
        rec["zmp_believed"][idx, k], rec["zmp_believed_valid"][idx, k] = self._believed_zmp(
            state, idx, self._believed_acceleration(state, idx))
        for b in idx:
            state.runs[b].n_samples = k + 1
        self._ends(k, state, step, idx)
        state.refresh()

    def _clearance(self, X: np.ndarray) -> np.ndarray:
        """The swing sole's lower landmark height per run (m): FK of the swing sole's two frames
        (t2biped.robot.model.landmarks), for the batch at once where the chain allows
        (:class:`~t2biped.robot.frames_batch.FramePositions`, equal to Pinocchio's FK to 1e-16 m;
        recorded, never fed back), else Pinocchio's per run."""
        if self._sole is not None:
            return self._sole.positions(X[:, :6])[:, :, 2].min(axis=1)
        model, data = self.model, self.data
        _, heel, toe = self._consts
        out = np.empty(X.shape[0])
        for i in range(X.shape[0]):
            pin.forwardKinematics(model, data, X[i, :6])
            pin.updateFramePlacement(model, data, heel)
            pin.updateFramePlacement(model, data, toe)
            out[i] = min(data.oMf[heel].translation[2], data.oMf[toe].translation[2])
        return out

    def _true_zmp(self, X: np.ndarray, step: Any, idx: np.ndarray) -> np.ndarray:
        """The plant's own ZMP where it has one (the true model under model error); else the welded
        model's from the true state, and where the foot is pulled off the ground, the CoM projection."""
        zmp = np.empty((idx.size, 2))
        own = np.zeros(idx.size, dtype=bool) if step.zmp is None else np.isfinite(step.zmp[idx]).all(axis=1)
        if own.any():
            zmp[own] = step.zmp[idx[own]]
        for i in np.flatnonzero(~own):
            b = idx[i]
            zmp[i] = _flat_foot_zmp_unchecked(self.model, self.data, X[b], step.acceleration[b], self._consts[0])[0]
        return zmp

    def _ends(self, k: int, state: BatchState, step: Any, idx: np.ndarray) -> None:
        """A physical fall stops its run; with ``stop_at_tip``, so does a true ZMP off the sole."""
        for b in idx[step.fallen[idx]]:
            run = state.runs[b]
            run.physical_fall = True
            run.fall_time = float(self.t[k] + step.fall_offset[b])
            run.fall_cause = str(step.fall_cause[b]) if step.fall_cause is not None else ""
            state.active[b] = False
        if self.stop_at_tip:
            standing = idx[~step.fallen[idx]]
            for b in standing[self._tipped(state.rec["zmp_true"][standing, k, 0], k)]:
                state.runs[b].tip_stop = True
                state.active[b] = False

    def _believed_zmp(self, state: BatchState, idx: np.ndarray,
                      a_believed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The believed ZMP of the active runs (len(idx), 2) and whether it exists (len(idx),):
        :func:`believed_zmp` for the batch, the ground wrench in one RNEA call where Pinocchio has
        it (equal to the centroidal one to rounding, 1e-15 relative; recorded, never fed back)."""
        belief = state.belief[idx]
        if self._wrench is None:
            pairs = [_flat_foot_zmp_unchecked(self.model, self.data, belief[i], a_believed[i], self._consts[0])
                     for i in range(idx.size)]
            return (np.array([p for p, _ in pairs]).reshape(-1, 2), np.array([ok for _, ok in pairs], dtype=bool))
        _, point, valid = self._wrench.points(np.ascontiguousarray(belief[:, :6]),
                                              np.ascontiguousarray(belief[:, 6:]), a_believed)
        for i in np.flatnonzero(~valid):  # no ground contact implied: the believed CoM's ground projection
            point[i] = _total_com_unchecked(self.model, self.data, belief[i, :6])[1][:2]
        return point, valid

    def _believed_acceleration(self, state: BatchState, idx: np.ndarray) -> np.ndarray:
        """ABA at the beliefs with tau(k), (len(idx), nv): one ``pin.abaInParallel`` for the batch
        (equal to ``pin.aba`` per state to a few ulps, 1e-15 relative: the pool runs the algorithm
        in another frame convention; the believed ZMP is recorded, never fed back), or ``pin.aba``
        per run."""
        nv = self.model.nv
        out = np.empty((idx.size, nv))
        if not idx.size:
            return out
        belief, tau = state.belief[idx], state.tau[idx]
        if self.pool is not None:
            pin.abaInParallel(1, self.pool, np.ascontiguousarray(belief[:, :nv]).T,
                              np.ascontiguousarray(belief[:, nv:]).T, np.ascontiguousarray(tau).T, out.T)
        else:
            for i in range(idx.size):
                out[i] = pin.aba(self.model, self.data, belief[i, :nv], belief[i, nv:], tau[i])
        return out

    def _tipped(self, x_zmp: np.ndarray, k: int) -> np.ndarray:
        """margin(x_zmp) < 0 (eq. 3) in sample k's support, for the runs' true ZMPs at once, without
        :func:`~t2biped.robot.zmp.margin`'s checks for a finite ZMP; a NaN or inf goes through it and
        raises as before."""
        heel, toe = float(self.support[k, 0]), float(self.support[k, 1])
        if not np.isfinite(x_zmp).all():
            margin(x_zmp, heel, toe)  # raises, naming the non-finite ZMP
        return np.minimum(toe - x_zmp, x_zmp - heel) < 0
