r"""World positions of a few frames for a batch of configurations, in NumPy: forward kinematics
over the batch for chains of revolute joints about the x, y or z axis.

For joint j with parent i, placement :math:`(R_p, p_p)` and angle :math:`q_j`,

.. math:: R_j = R_i R_p \, \mathrm{Rot}_{axis}(q_j), \qquad p_j = p_i + R_i p_p,

and a frame on joint j at :math:`(R_f, p_f)` sits at :math:`p_j + R_j p_f`, every product
over the batch at once. Pinocchio's ``forwardKinematics`` computes the same placements
one configuration per call; the two agree to rounding (1e-16 m). The loop uses this for
what it only records (the swing sole's clearance), never for what it feeds back.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ParameterError

__all__ = ["FramePositions"]

_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


class FramePositions:
    """``positions(q)`` -> (N, n_frames, 3) world positions (m) of ``frames`` of ``model``.

    The joints from the root to the frames must be revolute about a coordinate axis
    (``JointModelRX``/``RY``/``RZ``); a :class:`ParameterError` names one that is not.
    """

    def __init__(self, model: pin.Model, frames: list[str]) -> None:
        ids = [model.getFrameId(name) for name in frames]
        for name, fid in zip(frames, ids):
            if fid >= model.nframes:
                raise ParameterError(f"model {model.name!r} has no frame {name!r}")
        needed: set[int] = set()
        for fid in ids:
            j = model.frames[fid].parentJoint
            while j > 0:
                needed.add(j)
                j = model.parents[j]
        self._chain = []
        for j in sorted(needed):  # a parent's index is below its children's
            kind = model.joints[j].shortname()
            if kind not in _AXES:
                raise ParameterError(f"FramePositions takes revolute joints about x, y or z; joint "
                                     f"{model.names[j]!r} is {kind}")
            placement = model.jointPlacements[j]
            self._chain.append((j, model.parents[j], model.joints[j].idx_q, _AXES[kind],
                                np.array(placement.rotation), np.array(placement.translation)))
        self._frames = [(model.frames[f].parentJoint, np.array(model.frames[f].placement.translation))
                        for f in ids]
        # A planar chain (one axis, placements unrotated): R_j is the rotation by the summed angles,
        # so each joint costs a cosine and a sine over the batch instead of two 3 x 3 products.
        axes = {axis for _, _, _, axis, _, _ in self._chain}
        self._planar = len(axes) <= 1 and all(np.array_equal(Rp, np.eye(3)) for *_, Rp, _ in self._chain)
        self._axis = axes.pop() if axes else 1

    def positions(self, q: np.ndarray) -> np.ndarray:
        if self._planar:
            return self._planar_positions(q)
        N = q.shape[0]
        R = {0: np.broadcast_to(np.eye(3), (N, 3, 3))}
        p = {0: np.zeros((N, 3))}
        for j, parent, iq, axis, Rp, pp in self._chain:
            Ri, pi = R[parent], p[parent]
            p[j] = pi + Ri @ pp
            c, s = np.cos(q[:, iq]), np.sin(q[:, iq])
            Rq = np.zeros((N, 3, 3))
            a, b = [k for k in range(3) if k != axis]
            Rq[:, axis, axis] = 1.0
            Rq[:, a, a], Rq[:, b, b] = c, c
            # Rot_x: (y, z) block [[c, -s], [s, c]]; Rot_y: (z, x) block, i.e. x' = c x + s z
            sign = -1.0 if axis != 1 else 1.0
            Rq[:, a, b], Rq[:, b, a] = sign * s, -sign * s
            R[j] = (Ri @ Rp) @ Rq
        out = np.empty((N, len(self._frames), 3))
        for n, (j, pf) in enumerate(self._frames):
            out[:, n] = p[j] + R[j] @ pf
        return out

    def _planar_positions(self, q: np.ndarray) -> np.ndarray:
        """:meth:`positions` of a planar chain: angle sums, and each offset turned in the plane
        about the common axis (for y: x' = c x + s z, z' = -s x + c z)."""
        N = q.shape[0]
        axis = self._axis
        a, b = [k for k in range(3) if k != axis]
        sign = 1.0 if axis == 1 else -1.0  # Rot_y turns z toward x; Rot_x, Rot_z turn a toward b
        angle = {0: np.zeros(N)}
        trig = {0: (np.ones(N), np.zeros(N))}
        p = {0: np.zeros((N, 3))}

        def turned(joint: int, offset: np.ndarray) -> np.ndarray:
            c, s = trig[joint]
            out = np.empty((N, 3))
            out[:, axis] = offset[axis]
            out[:, a] = c * offset[a] + (sign * offset[b]) * s
            out[:, b] = c * offset[b] - (sign * offset[a]) * s
            return out

        for j, parent, iq, _, _, pp in self._chain:
            p[j] = p[parent] + turned(parent, pp)
            angle[j] = angle[parent] + q[:, iq]
            trig[j] = (np.cos(angle[j]), np.sin(angle[j]))
        out = np.empty((N, len(self._frames), 3))
        for n, (j, pf) in enumerate(self._frames):
            out[:, n] = p[j] + turned(j, pf)
        return out
