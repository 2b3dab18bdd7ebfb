"""The MuJoCo plant as a walk driver: both feet free, the walker coordinates exposed.

A thin layer over :class:`t2biped.plants.mujoco.MujocoPlant` (which is not
changed): its model already has both feet free on the floor (the stance
foot on a planar base, the swing foot at the end of the chain, both
colliding). This driver gives the controller the full walker state
(``qpos``, ``qvel``: base x, z, pitch of the stance sole, then the six
joints), and reports, at the start of each hold, each foot's measured ground
force and centre of pressure (from ``mj_contactForce``), the pitch of both
feet and the swing sole's clearance. The support exchange is the plant's
relabelling (no impact: the contacts did it); the world CoM before and
after it is compared.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ..robot.params import BipedParams
from .mujoco import MujocoPlant, _pitch

__all__ = ["MujocoWalkDriver"]


class MujocoWalkDriver:
    """One MuJoCo run of a preview walk (see the module docstring)."""

    def __init__(self, params: BipedParams, dt: float = 0.025, contact=None) -> None:
        self.params = params
        self.plant = MujocoPlant(params, dt=dt, n_runs=1, contact=contact)
        m = self.plant.model
        self._sites = {name: m.site(name).id for name in (
            "stance_heel", "stance_toe", "swing_heel", "swing_toe", "stance_sole_frame", "swing_sole_frame")}
        self._trunk = m.body("trunk").id

    @classmethod
    def for_walk(cls, params: BipedParams, dt: float, contact=None) -> "MujocoWalkDriver":
        """The walk loop's plant at the hold ``dt`` (s) with MuJoCo's ``contact`` parameters."""
        return cls(params, dt=dt, contact=contact)

    @property
    def data(self) -> mujoco.MjData:
        return self.plant.datas[0]

    def reset(self, plan) -> None:
        self.plant.reset(plan.x[:1])

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        return d.qpos.copy(), d.qvel.copy()

    def world_com(self) -> np.ndarray:
        d = self.data
        mujoco.mj_forward(self.plant.model, d)
        return d.subtree_com[0].copy()

    def exchange(self) -> dict[str, float]:
        before = self.world_com()
        self.plant.exchange(np.array([True]))
        after = self.world_com()
        return {"com_jump": float(np.max(np.abs(after - before)))}

    def step(self, tau: np.ndarray, contacts: np.ndarray, share: float) -> dict:
        m, d = self.plant.model, self.data
        mujoco.mj_kinematics(m, d)
        s = self._sites
        soles = np.array([[d.site_xpos[s["stance_heel"]][0], d.site_xpos[s["stance_toe"]][0]],
                          [d.site_xpos[s["swing_heel"]][0], d.site_xpos[s["swing_toe"]][0]]])
        pitch = np.array([_pitch(d.site_xmat[s["stance_sole_frame"]].reshape(3, 3)),
                          _pitch(d.site_xmat[s["swing_sole_frame"]].reshape(3, 3))])
        clearance = min(d.site_xpos[s["swing_heel"]][2], d.site_xpos[s["swing_toe"]][2])
        trunk_pitch = _pitch(d.xmat[self._trunk].reshape(3, 3))
        rep = self.plant.step(np.asarray(tau, float)[None])
        st, sw = self.plant.stance_contact, self.plant.swing_contact
        fz = np.array([st.force[0, 2], sw.force[0, 2]])
        fz = np.where(np.isfinite(fz), fz, 0.0)
        cop = np.array([st.cop[0, 0], sw.cop[0, 0]])
        total = float(np.nansum(cop * fz) / fz.sum()) if fz.sum() > 0 else math.nan
        return {"soles": soles, "pitch": pitch, "fz": fz, "cop": cop, "total_cop": total,
                "swing_clearance": float(clearance), "swing_touch": bool(fz[1] > 0), "trunk_pitch": trunk_pitch,
                "fallen": bool(rep.fallen[0]), "fall_offset": float(np.nan_to_num(rep.fall_offset[0])),
                "tipped": bool(abs(rep.foot_pose[0, 2]) > self.plant.fall.max_foot_pitch or rep.fallen[0]),
                "cause": "stance foot tipped or hip collapsed (MuJoCo fall criterion)" if rep.fallen[0] else ""}
