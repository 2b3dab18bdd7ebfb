r"""Forward kinematics of the planar biped in closed form, one vectorized call for a batch.

The stance-rooted model (:func:`t2biped.robot.model.stance_model`) is a
serial chain of revolute joints about the world y axis whose placements
are pure translations. With :math:`\theta_j = q_1 + \dots + q_j` the
absolute pitch of link j and :math:`(t_{x,j}, t_{z,j})` the translation of
joint j in its parent link, the joint origins in the sagittal plane are

.. math::  p_j = p_{j-1} + R(\theta_{j-1}) t_j, \qquad
   R(\theta) = \begin{pmatrix} \cos\theta & \sin\theta \\ -\sin\theta & \cos\theta \end{pmatrix}

(:math:`\theta_0 = 0`, :math:`p_0 = 0`: the universe), and a frame fixed
to link j at :math:`t_f` sits at :math:`p_j + R(\theta_j) t_f`: the x and z
of Pinocchio's ``oMi`` / ``oMf`` translations, for every state of a batch
at once (a dozen NumPy calls instead of one ``pin.forwardKinematics`` per
state). The rotations are not summed angles but composed as Pinocchio
composes them (oMi = oMi[parent] liMi, the products of the cosines and
sines of each q_j, without fused multiply-adds), and the translations are
accumulated in its order, so the numbers equal Pinocchio's bit for bit
(``tests/test_batch_kinematics.py``, on this build of NumPy and Pinocchio)
and a state's do not depend on its batch (elementwise operations only).

:meth:`PlanarChain.of` returns ``None`` for a model that is not such a
chain; the loop then keeps Pinocchio, one state at a time.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pinocchio as pin

from ..robot.model import is_revolute_y_chain

__all__ = ["PlanarChain"]


class PlanarChain:
    """x and z (m) of chosen frames of a serial revolute-y chain, for a batch of q (n, nq)."""

    def __init__(self, model: pin.Model, frames: Sequence[int]) -> None:
        nj = model.njoints
        # joint j's translation in its parent (the universe's rows: the chain's base, zero)
        self._t = np.array([[model.jointPlacements[j].translation[0], model.jointPlacements[j].translation[2]]
                            for j in range(1, nj)])
        self._frames = [(model.frames[f].parentJoint, model.frames[f].placement.translation[0],
                         model.frames[f].placement.translation[2]) for f in frames]

    @classmethod
    def of(cls, model: pin.Model, frames: Sequence[int]) -> "PlanarChain | None":
        """The chain of ``model`` for the frame ids ``frames``, or None where the closed form
        does not apply (a joint not revolute about y, not in series, or a rotated placement)."""
        if not is_revolute_y_chain(model):
            return None
        if any(not np.array_equal(model.frames[f].placement.rotation, np.eye(3)) for f in frames):
            return None
        return cls(model, frames)

    def positions(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, z), each (n, len(frames)): the frames' world positions at the states Q (n, nq).

        Pinocchio's operations in its order (module docstring): the rotations composed as
        (C c - S s, C s + S c), which is NumPy's complex product (C + iS)(c + is), cumulated
        over the chain; the translations as (C t_x + S t_z) + p_x and (-S t_x + C t_z) + p_z,
        cumulated in joint order."""
        n = Q.shape[0]
        rot = np.empty(Q.shape, dtype=complex)
        rot.real, rot.imag = np.cos(Q), np.sin(Q)
        rot = np.cumprod(rot, axis=1)                       # (cos, sin) of theta_j, j = 1..nq
        c, s = rot.real, rot.imag
        # the parent's rotation of each joint (the universe's: the identity)
        c_prev = np.concatenate([np.ones((n, 1)), c[:, :-1]], axis=1)
        s_prev = np.concatenate([np.zeros((n, 1)), s[:, :-1]], axis=1)
        tx, tz = self._t[:, 0], self._t[:, 1]
        px = np.cumsum(c_prev * tx + s_prev * tz, axis=1)
        pz = np.cumsum(-s_prev * tx + c_prev * tz, axis=1)
        xs, zs = [], []
        for joint, fx, fz in self._frames:
            if joint == 0:
                xs.append(np.full(n, fx))
                zs.append(np.full(n, fz))
                continue
            i = joint - 1
            xs.append((c[:, i] * fx + s[:, i] * fz) + px[:, i])
            zs.append((-s[:, i] * fx + c[:, i] * fz) + pz[:, i])
        return np.stack(xs, axis=1), np.stack(zs, axis=1)
