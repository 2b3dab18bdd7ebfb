r"""A contact plant: the biped in MuJoCo, the stance foot free on a ground plane.

The robot is :func:`t2biped.robot.mjcf.generate_mjcf`: the stance foot on a
planar base (x, z, pitch), then the stance model's six joints, so
``qpos[3:9], qvel[3:9]`` are the joint state x of
:func:`t2biped.robot.model.stance_model`. One ``MjData`` per run; a sample holds
the torque over T with ``mj_step(model, data, T / timestep)`` (MuJoCo's
own loop over substeps).

What :meth:`MujocoPlant.step` reports, at the start of the hold (after
``mj_forward`` with the new torque):

* ``acceleration``: the joint part ``qacc[3:9]`` (rad/s^2);
* ``cop``: the centre of pressure of the **stance** foot's contacts. With
  contact forces :math:`f_i` at points :math:`p_i`, the CoP on z = 0 is
  :math:`\sum_i p_i f_{z,i} / \sum_i f_{z,i}` (m), a convex combination of
  the contact points, NaN when :math:`\sum f_{z,i} \le 0` (no stance
  contact). Its y is that of the contact
  points only: the planar base, not the ground, carries the roll moment.
  The contact is soft: when the torque switches, the foot briefly takes up
  about 1 - solimp[0] of its unconstrained acceleration, so at that
  instant the CoP differs from the welded-foot ZMP (:func:`t2biped.robot.zmp.zmp`
  of x and ``acceleration``) by up to a few mm; the difference decays with
  the contact time constant (2 substeps) and is below 0.1 mm 5 ms into a
  hold (``tests/test_plant_mujoco.py``);
* ``ground_force``: :math:`\sum f_i` over every foot-ground contact (N);
* ``zmp``: the true ZMP, the CoP of every foot-ground contact (both feet),
  x measured from the stance sole point under the ankle (m); with no foot
  on the floor, the ground projection of the CoM. It is built
  from the measured contact forces, never from the raw accelerations: right
  after a torque switch the soft contact distorts ``qacc``, and the
  welded-foot ZMP of x and ``acceleration`` was 40 mm off the CoP at sample
  0 of the paper's step;
* ``support``: the support interval [back, front] along x from the same
  point (m): the stance sole, and its hull with the swing sole where the
  swing foot bears load;
* ``foot_pose``: the stance sole frame (the sole point under the ankle)
  in the world, (x, z, pitch);
* ``heel_contact`` / ``toe_contact``: some stance contact lies within
  ``edge_tolerance`` of the heel / toe edge (box-ground contacts sit on
  the box's corners).

A fall is judged at the end of the hold by :class:`FallCriterion`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..dynamics.exchange import mirror_q
from ..errors import ParameterError, ShapeError
from ..robot.mjcf import DEFAULT_CONTACT, ContactParams, generate_mjcf
from ..robot.params import DEFAULT_PARAMS, BipedParams
from .plant import Exchange, Plant, PlantStep

__all__ = ["MujocoPlant", "FallCriterion", "FootContact", "ContactParams"]


@dataclass(frozen=True)
class FallCriterion:
    """When a run counts as fallen, checked at the end of every hold.

    Any of: the stance foot's pitch beyond ``max_foot_pitch`` (the foot
    has rotated about its heel or toe edge: at 10 degrees the 0.10 m sole's
    far edge is 12 mm off the ground), the hip axis lower than
    ``min_hip_fraction`` of the straight-leg hip height
    (``BipedParams.leg_length``, 0.28 m), a non-finite state, or MuJoCo
    having reset the data after a bad position, velocity or acceleration
    (its BADQPOS / BADQVEL / BADQACC warnings).
    The last one is sticky (:attr:`MujocoPlant.diverged`): MuJoCo has
    replaced the state by its rest pose, so the run's state means nothing
    any more and every later step of it reports a fall at offset 0.
    """

    max_foot_pitch: float = math.radians(10.0)
    """|stance-foot pitch| above which the foot has tipped (rad)."""
    min_hip_fraction: float = 0.5
    """Hip height below this fraction of leg_length is a collapse (in (0, 1))."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_foot_pitch) and 0.0 < self.max_foot_pitch < math.pi):
            raise ParameterError(f"FallCriterion.max_foot_pitch must lie in (0, pi) rad, got {self.max_foot_pitch!r}")
        if not (math.isfinite(self.min_hip_fraction) and 0.0 < self.min_hip_fraction < 1.0):
            raise ParameterError(f"FallCriterion.min_hip_fraction must lie in (0, 1), got {self.min_hip_fraction!r}")


@dataclass
class FootContact:
    """Ground contact of one foot per run at the start of the last hold (NaN/False if inactive)."""

    force: np.ndarray
    """(B, 3) resultant ground force on this foot, world (N)."""
    cop: np.ndarray
    """(B, 2) centre of pressure (x, y) on z = 0 (m); NaN without a pressing contact."""
    heel: np.ndarray
    """(B,) bool: a contact at the heel edge."""
    toe: np.ndarray
    """(B,) bool: a contact at the toe edge."""

    @classmethod
    def empty(cls, n: int) -> "FootContact":
        return cls(np.full((n, 3), np.nan), np.full((n, 2), np.nan), np.zeros(n, bool), np.zeros(n, bool))


#: MuJoCo warnings after which it has reset the data (the state is lost).
_DIVERGED = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)


def _pitch(rotation: np.ndarray) -> float:
    """Pitch about +y of a rotation in the x-z plane (rad)."""
    return math.atan2(rotation[0, 2], rotation[0, 0])


class MujocoPlant(Plant):
    """``n_runs`` biped runs in MuJoCo (see the module docstring).

    ``params``: the robot; ``dt``: the sample time T (s), a whole number of
    ``contact.timestep`` substeps; ``contact``: the substep and contact
    model; ``fall``: the fall criterion; ``edge_tolerance``: how close (m,
    along the sole) a contact must be to the heel/toe edge to count as
    heel/toe contact.
    """

    @classmethod
    def from_config(cls, config, model, n_runs: int, seeds=None) -> "MujocoPlant":
        """The plant of a :class:`~t2biped.loop.config.SimConfig` for ``n_runs`` runs (one robot
        for the batch: ``model`` and ``seeds`` are not used)."""
        return cls(config.biped, dt=config.gait.dt, n_runs=n_runs)

    def __init__(self, params: BipedParams | None = None, dt: float = 0.025, n_runs: int = 1,
                 contact: ContactParams | None = None, fall: FallCriterion | None = None,
                 edge_tolerance: float = 1e-3) -> None:
        self.params = DEFAULT_PARAMS if params is None else params
        self.contact = DEFAULT_CONTACT if contact is None else contact
        self.fall = FallCriterion() if fall is None else fall
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt must be a finite number > 0, got {dt!r}")
        if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
            raise ParameterError(f"n_runs must be an integer >= 1, got {n_runs!r}")
        if not (math.isfinite(edge_tolerance) and 0 < edge_tolerance < self.params.sole_length / 2):
            raise ParameterError(f"edge_tolerance must lie in (0, sole_length / 2), got {edge_tolerance!r}")
        self.dt = float(dt)
        self.n_runs = int(n_runs)
        self.nstep = self.contact.substeps(self.dt)
        self.edge_tolerance = float(edge_tolerance)
        self.model = mujoco.MjModel.from_xml_string(generate_mjcf(self.params, self.contact))
        m = self.model
        self.datas = [mujoco.MjData(m) for _ in range(self.n_runs)]
        self._ground = m.geom("ground").id
        self._soles = {"stance": m.geom("stance_sole").id, "swing": m.geom("swing_sole").id}
        self._foot = {"stance": m.body("stance_foot").id, "swing": m.body("swing_foot").id}
        self._sole_site = m.site("stance_sole_frame").id
        self._trunk = m.body("trunk").id
        self._force6 = np.zeros(6)
        self.stance_contact = FootContact.empty(self.n_runs)
        self.swing_contact = FootContact.empty(self.n_runs)
        self.reset(np.zeros((self.n_runs, 12)))

    # --- state ------------------------------------------------------------

    def _check(self, a: np.ndarray, cols: int, name: str) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        if a.shape != (self.n_runs, cols):
            raise ShapeError(f"{name} must have shape ({self.n_runs}, {cols}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf")
        return a

    def reset(self, x0: np.ndarray) -> None:
        """Stance sole flat at the origin, ``initial_depth`` into the ground, at rest; joints from x0."""
        x0 = self._check(x0, 12, "x0")
        for d, xi in zip(self.datas, x0):
            mujoco.mj_resetData(self.model, d)
            d.qpos[:3] = (0.0, -self.contact.initial_depth, 0.0)
            d.qpos[3:9] = xi[:6]
            d.qvel[3:9] = xi[6:]
            mujoco.mj_forward(self.model, d)
        self.diverged = np.zeros(self.n_runs, dtype=bool)
        """(B,) bool: MuJoCo reset this run's data after an unstable acceleration."""
        self.warnings: list[str] = []
        """MuJoCo's warning messages since the last reset."""

    @property
    def x(self) -> np.ndarray:
        return np.array([np.concatenate([d.qpos[3:9], d.qvel[3:9]]) for d in self.datas])

    @property
    def base_state(self) -> np.ndarray:
        """(B, 6) base coordinates and rates [base_x, base_z, base_pitch, and their rates] (m, rad, /s)."""
        return np.array([np.concatenate([d.qpos[:3], d.qvel[:3]]) for d in self.datas])

    @property
    def foot_pose(self) -> np.ndarray:
        """(B, 3) current stance sole frame in the world: (x [m], z [m], pitch [rad]).

        By construction of the MJCF this is ``qpos[0:3]`` (the pitch hinge
        passes through the sole point under the ankle)."""
        return np.array([d.qpos[:3] for d in self.datas])

    def kick(self, dx: np.ndarray) -> None:
        dx = self._check(dx, 12, "dx")
        for d, di in zip(self.datas, dx):
            d.qpos[3:9] += di[:6]
            d.qvel[3:9] += di[6:]

    def exchange(self, mask: np.ndarray) -> Exchange:
        """Re-root at the planned touch-down: the landing (swing) foot becomes the root.

        The contacts have already done the impact during the last hold; this
        is a relabelling of the same physical state. The new base is the
        landing foot's sole point under its ankle, with that foot's pitch and
        velocity; the joints are mirrored (q+_i = -q-_(5-i), the same on the
        rates), which keeps every link's absolute pitch (the base pitch
        carries the landing foot's orientation, so no flat foot is assumed).
        Both feet are the same box, so the old stance foot simply becomes the
        body called ``swing_foot``.
        """

        B = self.n_runs
        out = Exchange(stance_x=np.full(B, np.nan), energy_lost=np.full(B, np.nan),
                       qd_jump=np.full((B, 6), np.nan), landing_height=np.full(B, np.nan),
                       landing_pitch=np.full(B, np.nan))
        m, h = self.model, self.params.ankle_height
        body = self._foot["swing"]
        twist = np.zeros(6)
        for i in np.flatnonzero(mask):
            d = self.datas[i]
            mujoco.mj_forward(m, d)
            rot = d.xmat[body].reshape(3, 3)
            r = rot @ np.array([0.0, 0.0, -h])  # ankle -> sole point under it
            sole = d.xpos[body] + r
            # XBODY: at the body frame origin (the ankle); BODY would be at its CoM
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, body, twist, 0)
            omega, v_ankle = twist[:3], twist[3:]
            v_sole = v_ankle + np.cross(omega, r)
            q, qd = d.qpos[3:9].copy(), d.qvel[3:9].copy()
            pitch = _pitch(rot)
            out.landing_height[i], out.landing_pitch[i] = sole[2], pitch
            d.qpos[:3] = (sole[0], sole[2], pitch)
            d.qvel[:3] = (v_sole[0], v_sole[2], omega[1])
            d.qpos[3:9], d.qvel[3:9] = mirror_q(q), mirror_q(qd)
            mujoco.mj_forward(m, d)
            out.stance_x[i] = d.qpos[0]
        return out

    # --- one sample -------------------------------------------------------

    def _sole_pose(self, d: mujoco.MjData) -> np.ndarray:
        pos = d.site_xpos[self._sole_site]
        return np.array([pos[0], pos[2], _pitch(d.site_xmat[self._sole_site].reshape(3, 3))])

    def _sole_edges_x(self, d: mujoco.MjData, foot: str) -> tuple[float, float]:
        """World x of one foot's heel and toe edges on its sole (m)."""
        p, body = self.params, self._foot[foot]
        origin, rot = d.xpos[body], d.xmat[body].reshape(3, 3)
        heel = origin + rot @ np.array([-p.heel_length, 0.0, -p.ankle_height])
        toe = origin + rot @ np.array([p.toe_length, 0.0, -p.ankle_height])
        return float(min(heel[0], toe[0])), float(max(heel[0], toe[0]))

    def _support(self, d: mujoco.MjData, i: int, sole_x: float) -> np.ndarray:
        """Support interval [back, front] along x from the stance sole point (m).

        The stance sole; its hull with the swing sole where that foot bears
        load (vertical force > 0), as in double support or a scuff.
        """
        back, front = self._sole_edges_x(d, "stance")
        if self.swing_contact.force[i, 2] > 0:
            swing_back, swing_front = self._sole_edges_x(d, "swing")
            back, front = min(back, swing_back), max(front, swing_front)
        return np.array([back - sole_x, front - sole_x])

    def _contacts(self, d: mujoco.MjData, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Fill the foot contacts of run i from d's current contacts.

        Returns the total ground force (N) and its moment about the world
        origin (N m), both feet together.
        """
        p = self.params
        total, total_moment = np.zeros(3), np.zeros(3)
        for foot, report in (("stance", self.stance_contact), ("swing", self.swing_contact)):
            geom, body = self._soles[foot], self._foot[foot]
            force, moment = np.zeros(3), np.zeros(3)
            heel = toe = False
            origin, rot = d.xpos[body], d.xmat[body].reshape(3, 3)
            for j in range(d.ncon):
                con = d.contact[j]
                if {con.geom1, con.geom2} != {geom, self._ground}:
                    continue
                mujoco.mj_contactForce(self.model, d, j, self._force6)
                # Contact frame rows are (normal, tangent, tangent); the force
                # acts on geom2 along +normal, on geom1 the opposite.
                f = con.frame.reshape(3, 3).T @ self._force6[:3]
                f = f if con.geom2 == geom else -f
                force += f
                # The CoP on the floor from the normal forces alone: a convex combination of
                # the contact points. (The full moment about the origin adds z_i f_x,i / F_z
                # from the contact points' depth, unbounded as the foot unloads.)
                moment += (con.pos[1] * f[2], -con.pos[0] * f[2], 0.0)
                x_local = (rot.T @ (con.pos - origin))[0]
                heel |= x_local <= -p.heel_length + self.edge_tolerance
                toe |= x_local >= p.toe_length - self.edge_tolerance
            report.force[i] = force
            report.cop[i] = (-moment[1] / force[2], moment[0] / force[2]) if force[2] > 0 else np.nan
            report.heel[i], report.toe[i] = heel, toe
            total += force
            total_moment += moment
        return total, total_moment

    def _fell(self, d: mujoco.MjData, i: int) -> str:
        """Why run i fell during the last hold (:data:`FALL_CAUSES`), or "" if it did not."""
        if any(d.warning[w].number > 0 for w in _DIVERGED):
            self.diverged[i] = True
        if self.diverged[i] or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return "diverged"
        mujoco.mj_kinematics(self.model, d)  # mj_step leaves xpos one substep behind qpos
        # The stance foot's pitch is the root's base_pitch hinge angle, which MuJoCo integrates
        # unwrapped; the pitch read off its rotation is wrapped into (-pi, pi]. A foot spun through
        # a whole turn within one hold reads as flat there (seen: a stance foot lifting off under a
        # 5.6 N m ankle torque spun through whole turns, its ankle at -6.1 rad and -1,354 rad/s at the
        # hold's end), so the hinge angle is judged as well.
        pitch = max(self._sole_pose(d)[2], float(d.qpos[2]), key=abs)
        if abs(pitch) > self.fall.max_foot_pitch:
            return f"the stance foot pitched {math.degrees(pitch):+.1f} deg (limit {math.degrees(self.fall.max_foot_pitch):.0f})"
        hip_z = d.xpos[self._trunk][2]
        if hip_z < self.fall.min_hip_fraction * self.params.leg_length:
            return f"the hip sank to {hip_z:.3f} m (limit {self.fall.min_hip_fraction * self.params.leg_length:.3f})"
        return ""

    def step(self, tau: np.ndarray, active: np.ndarray | None = None) -> PlantStep:
        B, m = self.n_runs, self.model
        active = np.ones(B, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if active.shape != (B,):
            raise ShapeError(f"active must have shape ({B},), got {active.shape}")
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (B, 6):
            raise ShapeError(f"tau must have shape ({B}, 6), got {tau.shape}")
        if not np.all(np.isfinite(tau[active])):
            raise ValueError("tau contains NaN or inf on an active run")
        if np.any(np.abs(tau[active]) >= mujoco.mjMAXVAL):
            # MuJoCo would silently zero such a control (its BADCTRL warning).
            raise ValueError(f"tau beyond MuJoCo's limit of {mujoco.mjMAXVAL:g} N m on an active run")
        acc = np.full((B, 6), np.nan)
        force = np.full((B, 3), np.nan)
        pose = np.full((B, 3), np.nan)
        zmp = np.full((B, 2), np.nan)
        support = np.full((B, 2), np.nan)
        fallen = np.zeros(B, dtype=bool)
        self.stance_contact = FootContact.empty(B)
        self.swing_contact = FootContact.empty(B)
        stale = active & self.diverged
        fallen[stale] = True
        cause = np.full(B, "", dtype=object)
        cause[stale] = "diverged"
        # MuJoCo's default warning handler prints and appends to
        # ./MUJOCO_LOG.TXT; a divergence is reported through ``diverged``.
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.warnings.append)
        try:
            for i in np.flatnonzero(active & ~self.diverged):
                d = self.datas[i]
                d.ctrl[:] = tau[i]
                mujoco.mj_forward(m, d)
                acc[i] = d.qacc[3:9]
                force[i], moment = self._contacts(d, i)
                pose[i] = self._sole_pose(d)
                support[i] = self._support(d, i, pose[i, 0])
                if force[i, 2] > 0:  # the CoP of both feet, from the stance sole point under the ankle
                    zmp[i] = (-moment[1] / force[i, 2] - pose[i, 0], moment[0] / force[i, 2])
                else:  # no foot on the floor: the weight's line, the CoM's ground projection
                    com = d.subtree_com[self._foot["stance"]]
                    zmp[i] = (com[0] - pose[i, 0], com[1])
                mujoco.mj_step(m, d, self.nstep)
                cause[i] = self._fell(d, i)
                fallen[i] = bool(cause[i])
        finally:
            mujoco.set_mju_user_warning(previous)
        return PlantStep(x=self.x, acceleration=acc, cop=self.stance_contact.cop.copy(), ground_force=force,
                         foot_pose=pose, heel_contact=self.stance_contact.heel.copy(),
                         toe_contact=self.stance_contact.toe.copy(), fallen=fallen,
                         fall_offset=np.where(fallen, np.where(stale, 0.0, self.dt), np.nan), zmp=zmp,
                         support=support, fall_cause=cause)
