r"""The paper's plant: single support with the stance foot welded to the ground.

.. math:: \dot x = [\dot q,\; \mathrm{ABA}(q, \dot q, \tau)]

integrated over T by :class:`t2biped.dynamics.process.BipedProcess` (one batched
call for the whole batch of runs). The ground supplies whatever wrench the
motion needs, so nothing here can tip: the flat-foot assumption is checked
by the loop from the ZMP (a ZMP off the sole is a tipping foot). The one
physical fall this plant can see is the foot being pulled off the ground:
a vertical ground reaction :math:`F_z \le 0` at the start of a hold
(``fall_offset`` 0).

Support exchange (:meth:`RigidPlant.exchange`): double support is
instantaneous. The tracked landing foot is first put flat on the floor (a
mass-weighted projection of the joint angles: the welded model lets it
end up to about 1 mm through the floor, pitched about 1 deg, at the paper
gait's touch-down), then it hits the ground inelastically
(:func:`t2biped.dynamics.touchdown.touchdown_map`: Pinocchio's impulse dynamics with a
contact on the landing foot; ``support`` says which points of the old
stance foot may stay on the ground, default "auto": the first consistent of
released, toe, heel, flat; an impact that would pull is kept as a recorded
velocity correction), then the legs are relabelled by the mirror map.
``touchdowns`` holds the last exchange's :class:`~t2biped.dynamics.exchange.Touchdown`
per run; the record's ``touchdown_landing`` keeps the foot's height and
pitch before it was put flat.

The centre of pressure reported is the welded model's ZMP where it exists
(:math:`F_z > 0`), from the ground wrench of the whole batch in one RNEA call
(:class:`~t2biped.robot.ground_batch.GroundWrenchBatch`); the foot pose is flat at the current stance ankle,
(stance_x, 0, 0) in the world, both edges in contact.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..dynamics.exchange import SUPPORTS
from ..dynamics.process import BipedProcess
from ..dynamics.touchdown import touchdown_map
from ..errors import ParameterError, ShapeError
from ..robot.ground_batch import GroundWrenchBatch
from ..robot.model import stance_model
from ..robot.params import BipedParams
from ..robot.uncertainty import plant_params_for_seed
from ..robot.zmp import _ground_wrench_unchecked, _wrench_constants, ground_point
from .plant import Exchange, Plant, PlantStep

__all__ = ["RigidPlant"]


class RigidPlant(Plant):
    """Welded-foot plant for ``n_runs`` runs of one stance model.

    ``model``: the stance-rooted Pinocchio model (6 DoF); ``dt``: T [s];
    ``substeps``: Dormand-Prince 5 steps per sample.
    """

    @classmethod
    def from_config(cls, config, model: pin.Model, n_runs: int, seeds=None) -> "RigidPlant":
        """The plant of a :class:`~t2biped.loop.config.SimConfig` for ``n_runs`` runs; ``seeds``
        draw each run's robot under model error (``config.model_error``, ``payload``)."""
        run_params = None
        if config.model_error or config.payload:

            seeds = range(n_runs) if seeds is None else seeds
            run_params = [plant_params_for_seed(config.biped, config.model_error, config.payload, int(s))
                          for s in seeds]
        return cls(model, dt=config.gait.dt, n_runs=n_runs, substeps=config.plant_substeps,
                   params=config.biped, support=config.impact_support, run_params=run_params)

    def __init__(self, model: pin.Model, dt: float, n_runs: int = 1, substeps: int = 10,
                 params: BipedParams | None = None, support: str = "auto",
                 run_params: "list[BipedParams] | None" = None) -> None:

        if support not in SUPPORTS:
            raise ParameterError(f"support must be one of {SUPPORTS}, got {support!r}")
        self.params = BipedParams() if params is None else params
        self.support = support
        self.stance_x = np.zeros(int(n_runs))
        self.model = model
        self.data = model.createData()
        self.dt = float(dt)
        self.n_runs = int(n_runs)
        self.process = BipedProcess(model, dt=dt, substeps=substeps)
        # Model error: each run's own plant (``run_params``); runs sharing
        # parameters share one batched process. The exchange always uses the
        # nominal geometry, which model error does not change.
        self._groups: list[tuple[np.ndarray, BipedProcess, pin.Model, pin.Data]] = []
        if run_params is not None:

            if len(run_params) != self.n_runs:
                raise ParameterError(f"run_params needs {self.n_runs} entries, got {len(run_params)}")
            keys = [p.to_dict().__repr__() for p in run_params]
            for key in dict.fromkeys(keys):
                members = np.array([i for i, k in enumerate(keys) if k == key])
                m = stance_model(run_params[members[0]])
                self._groups.append((members, BipedProcess(m, dt=dt, substeps=substeps), m, m.createData()))
        else:
            self._groups.append((np.arange(self.n_runs), self.process, model, self.data))
        # each group's gravity and static-body wrench (its own model's), made once: not per step;
        # and its batched ground wrench (one RNEA call for the group's runs), where Pinocchio has it
        self._constants = [_wrench_constants(g[2]) for g in self._groups]
        self._wrenches = [GroundWrenchBatch(g[2]) if GroundWrenchBatch.available else None for g in self._groups]
        self._impact_params = [self.params] * self.n_runs if run_params is None else list(run_params)
        self._x = np.zeros((self.n_runs, 12))

    def reset(self, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self.n_runs, 12):
            raise ShapeError(f"x0 must have shape ({self.n_runs}, 12), got {x0.shape}")
        self._x = x0.copy()
        self.stance_x = np.zeros(self.n_runs)

    def exchange(self, mask: np.ndarray) -> Exchange:

        B = self.n_runs
        out = Exchange(stance_x=self.stance_x.copy(), energy_lost=np.full(B, np.nan),
                       qd_jump=np.full((B, 6), np.nan), landing_height=np.full(B, np.nan),
                       landing_pitch=np.full(B, np.nan), pull_impulse=np.full((B, 2), np.nan))
        x = self._x.copy()
        self.touchdowns: dict[int, object] = {}
        for b in np.flatnonzero(mask):
            td = touchdown_map(x[b], self._impact_params[b], self.support)
            res = td.impact
            x[b] = res.x_post
            self.stance_x[b] += res.stance_shift
            self.touchdowns[int(b)] = td
            out.energy_lost[b], out.qd_jump[b] = res.energy_lost, res.qd_jump
            # how far the tracked foot was from flat on the floor, before it was put there
            out.landing_height[b], out.landing_pitch[b] = td.landing_height, td.landing_pitch
            out.pull_impulse[b] = td.pull_impulse
        self._x = x
        out.stance_x = self.stance_x.copy()
        return out

    @property
    def x(self) -> np.ndarray:
        return self._x.copy()

    def kick(self, dx: np.ndarray) -> None:
        self._x = self._x + dx

    def step(self, tau: np.ndarray, active: np.ndarray | None = None) -> PlantStep:
        B = self.n_runs
        active = np.ones(B, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        x = self._x
        acc = np.full((B, 6), np.nan)
        force = np.full((B, 3), np.nan)
        cop = np.full((B, 2), np.nan)
        fallen = np.zeros(B, dtype=bool)
        x_next = x.copy()
        for (members, process, model, data), constants, wrench in zip(self._groups, self._constants,
                                                                      self._wrenches):
            run = members[active[members]]
            if not run.size:
                continue
            q, v = np.ascontiguousarray(x[run, :6]), np.ascontiguousarray(x[run, 6:])
            acc[run] = process.acceleration(q, v, tau[run])
            if wrench is not None:  # every batch size takes this path: a run is the same in any batch
                force[run], cop[run], pressed = wrench.points(q, v, acc[run])  # NaN where not pressed
                fallen[run] = ~pressed
            else:  # the plant's own model and data, made together: checked once, not per run and sample
                for i in run:
                    force[i], moment = _ground_wrench_unchecked(model, data, x[i, :6], x[i, 6:], acc[i], constants)
                    point = ground_point(force[i], moment)
                    if point is None:
                        fallen[i] = True
                    else:
                        cop[i] = point
            moving = run[~fallen[run]]
            if moving.size:
                x_next[moving] = process(x[moving], tau[moving])
        self._x = x_next
        contact = active & ~fallen
        world_cop = cop + np.column_stack([self.stance_x, np.zeros(B)])
        return PlantStep(x=x_next.copy(), acceleration=acc, cop=world_cop, ground_force=force,
                         foot_pose=np.where(active[:, None], np.column_stack([self.stance_x, np.zeros((B, 2))]),
                                            np.nan),
                         heel_contact=contact.copy(), toe_contact=contact.copy(), fallen=fallen,
                         fall_offset=np.where(fallen, 0.0, np.nan), zmp=cop.copy())
