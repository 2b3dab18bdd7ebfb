r"""The paper's plant: single support with the stance foot welded to the ground.

.. math:: \dot x = [\dot q,\; \mathrm{ABA}(q, \dot q, \tau)]

integrated over T by :class:`t2biped.dynamics.BipedProcess` (one batched
call for the whole batch of runs). The ground supplies whatever wrench the
motion needs, so nothing here can tip: the flat-foot assumption is checked
by the loop from the ZMP (a ZMP off the sole is a tipping foot). The one
physical fall this plant can see is the foot being pulled off the ground:
a vertical ground reaction :math:`F_z \le 0` at the start of a hold
(``fall_offset`` 0).

The centre of pressure reported is the welded model's ZMP where it exists
(:math:`F_z > 0`); the foot pose is the origin, both edges in contact.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..dynamics import BipedProcess
from ..errors import ShapeError
from ..zmp import ground_wrench
from .plant import Plant, PlantStep

__all__ = ["RigidPlant"]


class RigidPlant(Plant):
    """Welded-foot plant for ``n_runs`` runs of one stance model.

    ``model``: the stance-rooted Pinocchio model (6 DoF); ``dt``: T [s];
    ``substeps``: Dormand-Prince 5 steps per sample.
    """

    def __init__(self, model: pin.Model, dt: float, n_runs: int = 1, substeps: int = 10) -> None:
        self.model = model
        self.data = model.createData()
        self.dt = float(dt)
        self.n_runs = int(n_runs)
        self.process = BipedProcess(model, dt=dt, substeps=substeps)
        self._x = np.zeros((self.n_runs, 12))

    def reset(self, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self.n_runs, 12):
            raise ShapeError(f"x0 must have shape ({self.n_runs}, 12), got {x0.shape}")
        self._x = x0.copy()

    @property
    def x(self) -> np.ndarray:
        return self._x.copy()

    def kick(self, dx: np.ndarray) -> None:
        self._x = self._x + dx

    def step(self, tau: np.ndarray, active: np.ndarray | None = None) -> PlantStep:
        B = self.n_runs
        active = np.ones(B, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        idx = np.flatnonzero(active)
        x = self._x
        acc = np.full((B, 6), np.nan)
        force = np.full((B, 3), np.nan)
        cop = np.full((B, 2), np.nan)
        fallen = np.zeros(B, dtype=bool)
        if idx.size:
            acc[idx] = self.process.acceleration(np.ascontiguousarray(x[idx, :6]),
                                                 np.ascontiguousarray(x[idx, 6:]), tau[idx])
        model, data = self.model, self.data
        for i in idx:
            f, m = ground_wrench(model, data, x[i, :6], x[i, 6:], acc[i])
            force[i] = f
            if f[2] > 0:
                cop[i] = (-m[1] / f[2], m[0] / f[2])
            else:
                fallen[i] = True
        moving = idx[~fallen[idx]]
        x_next = x.copy()
        if moving.size:
            x_next[moving] = self.process(x[moving], tau[moving])
        self._x = x_next
        contact = active & ~fallen
        return PlantStep(x=x_next.copy(), acceleration=acc, cop=cop, ground_force=force,
                         foot_pose=np.where(active[:, None], 0.0, np.nan) * np.ones((B, 3)),
                         heel_contact=contact.copy(), toe_contact=contact.copy(), fallen=fallen,
                         fall_offset=np.where(fallen, 0.0, np.nan))
