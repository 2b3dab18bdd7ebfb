r"""The ground wrench of a batch of states in one C++ call: RNEA on the model put on a free base.

A fixed-base model (the stance foot welded to the universe) gets a free-flyer
joint at the world origin, with the welded bodies on it (:func:`free_base_model`).
At that joint's identity configuration, zero velocity and zero acceleration,
the generalized force RNEA returns for its six coordinates is the spatial force
the universe must transmit to hold the whole robot on its motion,

.. math:: \tau_{base} = \sum_i \left( I_i a_i + v_i \times^* I_i v_i - I_i a_g \right) = (F, M_O),

expressed in the base frame, which is the world: the force ``F`` (N) and the
moment about the origin ``M_O`` (N m) the ground must supply, the same wrench
:func:`t2biped.robot.zmp.ground_wrench` takes from the centroidal momentum rate
(another algorithm: the two agree to rounding, about 1e-15 relative). One
``pin.rneaInParallel`` call prices each state at about one RNEA, without a
Python call per state.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["free_base_model", "GroundWrenchBatch"]


def free_base_model(model: pin.Model) -> pin.Model:
    """``model`` on a free-flyer joint at the world origin: joint j of ``model`` is joint j + 1
    here, with the same placement, inertia and name; the bodies ``model`` welds to the
    universe (``model.inertias[0]``) ride on the free-flyer."""
    ext = pin.Model()
    ext.name = f"{model.name}_on_free_base"
    ext.gravity = model.gravity
    base = ext.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "free_base")
    ext.appendBodyToJoint(base, model.inertias[0], pin.SE3.Identity())
    for j in range(1, model.njoints):
        joint = ext.addJoint(model.parents[j] + 1, model.joints[j], model.jointPlacements[j], model.names[j])
        ext.appendBodyToJoint(joint, model.inertias[j], pin.SE3.Identity())
    return ext


class GroundWrenchBatch:
    """``wrench(q, v, a)`` -> (force (N, 3), moment about O (N, 3)) for N states of ``model``.

    ``q`` (N, nq), ``v`` and ``a`` (N, nv) finite floats (a hot path: no checks). Needs
    ``pin.rneaInParallel`` (:attr:`available`); the caller keeps a per-state fallback.
    """

    available = hasattr(pin, "rneaInParallel") and hasattr(pin, "ModelPool")

    def __init__(self, model: pin.Model) -> None:
        self.model = free_base_model(model)
        self.pool = pin.ModelPool(self.model, 1)
        self._nq, self._nv = model.nq, model.nv

    def __call__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        N = q.shape[0]
        # (N, dim) rows, handed over as the (dim, N) column batches Pinocchio takes
        Q = np.zeros((N, 7 + self._nq))
        Q[:, 6] = 1.0  # the free-flyer's identity: translation 0, quaternion (0, 0, 0, 1)
        Q[:, 7:] = q
        V = np.zeros((N, 6 + self._nv))
        V[:, 6:] = v
        A = np.zeros((N, 6 + self._nv))
        A[:, 6:] = a
        tau = np.empty((N, 6 + self._nv))
        pin.rneaInParallel(1, self.pool, Q.T, V.T, A.T, tau.T)
        return tau[:, :3], tau[:, 3:6]

    def points(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force (N, 3), ZMP (N, 2) on z = 0, valid (N,)): p = (-M_y / F_z, M_x / F_z) where
        F_z > 0 (:func:`t2biped.robot.zmp.ground_point`), NaN where no ZMP exists."""
        force, moment = self(q, v, a)
        fz = force[:, 2]
        valid = fz > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            point = np.column_stack([-moment[:, 1] / fz, moment[:, 0] / fz])
        point[~valid] = np.nan
        return force, point, valid
