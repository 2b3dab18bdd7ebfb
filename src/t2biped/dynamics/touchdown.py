"""The touch-down of a tracked (not nominal) gait: the landing foot put flat on the floor first
(the smallest mass-weighted change of the joints), then the plastic impact of
:func:`t2biped.dynamics.exchange.impact_map`; an impact that would pull on a foot is recorded as a
correction instead (``Touchdown.pulled``, ``pull_impulse``). The rigid plant's exchange.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from .exchange import ImpactResult, Support, _check_support, impact_map
from ..robot.model import as_vector, stance_model, total_com
from ..robot.params import BipedParams, DEFAULT_PARAMS

__all__ = ["Touchdown", "land_flat", "touchdown_map"]


# --- touch-down of a tracked gait: land the foot flat first -----------------

#: Gauss-Newton iterations and tolerance (m, rad) of the landing projection.
_LAND_ITERATIONS = 20
_LAND_TOL = 1e-14


@dataclass(frozen=True)
class Touchdown:
    """A touch-down of a tracked (not nominal) gait: the landing foot put
    flat on the floor, then the impact (see :func:`touchdown_map`).

    ``impact`` is :func:`impact_map` of the landed state ``x_landed``; when
    that plastic impact would pull on a foot (``pulled``), its velocity
    change is a recorded correction instead: ``impact.impulse`` and
    ``impact.stance_impulse`` are then zero and ``pull_impulse`` holds the
    normal impulses (landing, old stance) it would have taken."""

    impact: ImpactResult
    x_landed: np.ndarray
    """(12,) the state the impact acted on, OLD coordinates: q put flat on
    the floor, qd unchanged."""
    landing_height: float
    """Largest ``abs(z)`` of the landing heel and toe BEFORE the projection (m)."""
    landing_pitch: float
    """Pitch of the landing foot before the projection (rad)."""
    landing_dq: float
    """``max(abs(q_landed - q_pre))`` (rad): the size of the projection."""
    com_shift: float
    """How far the projection moved the world CoM (m, max over x, z)."""
    pulled: bool
    """True if the plastic impact of the landed state would pull on a foot
    (a normal impulse < 0): the velocity change is then a correction."""
    pull_impulse: np.ndarray
    """(2,) the normal impulses (landing, old stance) the plastic impact
    would apply (N s); zero when it does not pull."""

    @property
    def x_post(self) -> np.ndarray:
        return self.impact.x_post


def _landing_residual(model: pin.Model, data: pin.Data, q: np.ndarray, height: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(z, pitch) of the landing sole point (below the swing ankle) and its Jacobian in q."""
    ankle = model.getJointId("swing_ankle")
    pin.computeJointJacobians(model, data, q)
    pose = data.oMi[ankle] * pin.SE3(np.eye(3), np.array([0.0, 0.0, -height]))
    pitch = math.atan2(pose.rotation[0, 2], pose.rotation[0, 0])
    J6 = pin.getJointJacobian(model, data, ankle, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    r = pose.translation - data.oMi[ankle].translation
    lin = J6[:3] - np.cross(r, J6[3:].T).T  # velocity of the sole point
    return np.array([pose.translation[2], pitch]), np.stack([lin[2], J6[4]])


@lru_cache(maxsize=8)
def _stance(params: BipedParams) -> tuple[pin.Model, pin.Data]:
    model = stance_model(params)
    return model, model.createData()


def land_flat(q: np.ndarray, params: BipedParams | None = None) -> np.ndarray:
    r"""The joint angles nearest to ``q`` (6,) in the mass metric with the
    landing (swing) sole flat on the floor, its x kept:

    .. math:: q \leftarrow q - M^{-1} J^T (J M^{-1} J^T)^{-1} r(q),

    iterated (Gauss-Newton) to ``max(abs(r)) < 1e-14``, r = (z, pitch) of the sole point
    below the swing ankle, J = dr/dq. The stance foot stays welded. The
    same projection as the preview walk's welded plant
    (:meth:`t2biped.plants.rigid_walk.RigidWalkPlant.touchdown`)."""
    p = DEFAULT_PARAMS if params is None else params
    model, data = _stance(p)
    q = as_vector(q, 6, "q").copy()
    for _ in range(_LAND_ITERATIONS):
        res, J = _landing_residual(model, data, q, p.ankle_height)
        if np.max(np.abs(res)) < _LAND_TOL:
            break
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        MiJt = np.linalg.solve(M, J.T)
        q = q - MiJt @ np.linalg.solve(J @ MiJt, res)
    return q


def touchdown_map(x_pre: np.ndarray, params: BipedParams | None = None,
                  support: Support = "auto") -> Touchdown:
    """The touch-down of a tracked gait for the pre-impact state x_pre (12,),
    old stance coordinates.

    1. The landing foot is put flat on the floor (:func:`land_flat`; the
       tracking error of the welded plant leaves it up to about 1 mm below
       the floor and 1 deg pitched at the paper gait's touch-down). With the
       foot flat, the mirror map keeps every link, so the world CoM is
       continuous through the relabelling.
    2. The plastic impact of :func:`impact_map` (``support`` for the old
       stance foot) on the landed state: the landing foot is at rest after it.
    3. An impact may not pull: if either normal impulse (landing foot, old
       stance foot) is negative, the foot was moving away from the floor
       (on the paper gait: pitching toe-down, the heel rising). A rigid
       floor cannot stop that; the same mass-weighted velocity projection
       is then kept as a correction of the state (like the position in 1),
       its would-be impulses recorded in ``pull_impulse``, and the impulses
       reported are zero. Either way the kinetic energy lost is >= 0 (a
       mass-weighted projection).

    On a state with the foot flat, on the floor and landing (the nominal
    gait), steps 1 and 3 do nothing and the result is :func:`impact_map`'s.
    """
    _check_support(support)
    p = DEFAULT_PARAMS if params is None else params
    x = as_vector(x_pre, 12, "x_pre")
    model, data = _stance(p)
    pin.framesForwardKinematics(model, data, x[:6])
    height = max(abs(data.oMf[model.getFrameId(f)].translation[2]) for f in ("swing_heel", "swing_toe"))
    _, com0 = total_com(model, data, x[:6])
    q = land_flat(x[:6], p)
    _, com1 = total_com(model, data, q)
    landed = np.concatenate([q, x[6:]])
    res = impact_map(landed, p, support)
    pulls = np.array([res.impulse[1], res.stance_impulse[1]])
    pulled = bool(np.any(pulls < 0.0))
    if pulled:
        res = dataclasses.replace(res, impulse=np.zeros(3), stance_impulse=np.zeros(3), cop=float("nan"),
                                  stance_cop=float("nan"))
    return Touchdown(impact=res, x_landed=landed, landing_height=float(height), landing_pitch=float(x[:6].sum()),
                     landing_dq=float(np.max(np.abs(q - x[:6]))),
                     com_shift=float(np.max(np.abs((com1 - com0)[[0, 2]]))), pulled=pulled,
                     pull_impulse=np.where(pulled, pulls, 0.0))
