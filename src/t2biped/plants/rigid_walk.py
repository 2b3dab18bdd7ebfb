r"""The welded (Pinocchio) plant with double support: a walk driver.

Single support is the paper's plant: the stance foot welded flat to the
floor, :func:`pinocchio.aba` on :func:`t2biped.robot.model.stance_model`. While
the plan has both feet on the floor the swing sole is closed onto the floor
as one 6D contact at its sole point (under the ankle) by
``pin.constraintDynamics`` (Pinocchio 4.1: ``StdVec_RigidConstraintModel``,
``StdVec_RigidConstraintData``, ``initConstraintDynamics(model, data,
models, datas)``, Baumgarte correction in ``m_baumgarte_parameters``: Kp
100, Kd 20 by default). The planar chain leaves three of the six rows of
that contact empty, so the Delassus matrix is singular and the plain call
returns NaN: the proximal solver (``ProximalSettings``, mu = 1e-12) solves
it, to about 1e-13 in a static check.

Events:

* **touch-down** (first sample of double support): the landing sole is
  put flat on the floor (the joint configuration is projected, mass
  weighted, onto z = 0 and pitch = 0 of that sole; how far it was is
  recorded: ``landing_height``, ``landing_pitch``), then a plastic impact
  with both feet held (walker model, :func:`t2biped.control.whole_body.walker_model`):
  :math:`v^+ = v^- - M^{-1} J^T (J M^{-1} J^T)^{-1} J v^-`. The record
  keeps each foot's impulse, the energy lost, and the change of angular
  momentum about the landing point together with the impulse moments that
  caused it (the stance foot, welded, takes an impulse too, so it is not
  conserved in general).
* **exchange** (end of double support): the configuration is projected
  onto the closure (the Baumgarte drift, recorded as ``closure_fix``), the
  rates onto its tangent space, then the legs swap labels by the mirror map
  of :mod:`t2biped.dynamics.exchange`; the world CoM is compared before and after.

Every sample checks both feet: normal force >= -``force_tolerance``, each
foot's CoP inside its own sole, the tangential force at most ``friction``
times the normal one; a violation is a fall (reported like a tip). The
swing sole's lowest point is checked at every substep of single support:
its depth below the floor is reported (``swing_depth``), and the walk driver
counts it as a scuff or, next to lift-off and touch-down, an early contact
(:func:`t2biped.walk.loop.walk_preview`).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..control.whole_body import walker_model
from ..dynamics.exchange import mirror_q
from ..robot.model import stance_model, total_com
from ..robot.params import BipedParams
from ..robot.zmp import ground_wrench

__all__ = ["RigidWalkPlant"]


class RigidWalkPlant:
    """One welded-plant run of a preview walk (see the module docstring)."""

    def __init__(self, params: BipedParams, dt: float = 0.025, substeps: int = 25, baumgarte=(100.0, 20.0),
                 friction: float = 1.0, force_tolerance: float = 1e-6, scuff_tolerance: float = 1e-6,
                 prox_mu: float = 1e-12, impulse_tolerance: float = 1e-5) -> None:
        self.params = params
        self.dt, self.substeps = float(dt), int(substeps)
        self.friction = float(friction)
        self.force_tolerance = float(force_tolerance)
        """Normal force below -force_tolerance (N) is a pull: a fall."""
        self.scuff_tolerance = float(scuff_tolerance)
        """Swing sole lower than -scuff_tolerance (m) in single support is a scuff."""
        self.impulse_tolerance = float(impulse_tolerance)
        """A normal impulse below -impulse_tolerance (N s) at touch-down is a pull (flagged);
        1e-5 N s is 0.03 % of the robot's weight over one 25 ms sample."""
        self.model = stance_model(params)
        self.data = self.model.createData()
        self.walker = walker_model(params)
        self.wdata = self.walker.createData()
        m = self.model
        self._ankle = m.getJointId("swing_ankle")
        self._sole = pin.SE3(np.eye(3), np.array([0.0, 0.0, -params.ankle_height]))
        self._frames = {n: m.getFrameId(n) for n in ("swing_heel", "swing_toe", "stance_heel", "stance_toe")}
        self.kp, self.kd = baumgarte
        self.prox = pin.ProximalSettings(1e-13, prox_mu, 20)
        self.contact = None
        self.x_st = 0.0
        self.q = np.zeros(6)
        self.v = np.zeros(6)
        self.in_double = False
        self.scuffs = 0

    @classmethod
    def for_walk(cls, params: BipedParams, dt: float, contact=None) -> "RigidWalkPlant":
        """The walk loop's plant at the hold ``dt`` (s); ``contact`` (MuJoCo's contact
        parameters) has no meaning on the welded plant, whose contacts are closures."""
        return cls(params, dt=dt)

    # --- state -----------------------------------------------------------

    def reset(self, plan) -> None:
        self.q, self.v = plan.q[0].copy(), plan.qd[0].copy()
        self.x_st = float(plan.base[0, 0])
        self.in_double = False
        self.contact = None
        if plan.contacts[0, 1]:  # standing on both feet: close the chain where the plan puts the sole
            sole = self._sole_pose(self.q)
            self._close(pin.SE3(np.eye(3), np.array([sole.translation[0], sole.translation[1], 0.0])))
            self.in_double = True

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([[self.x_st, 0.0, 0.0], self.q]), np.concatenate([np.zeros(3), self.v]))

    def world_com(self, q: np.ndarray | None = None) -> np.ndarray:

        _, c = total_com(self.model, self.data, self.q if q is None else q)
        return c + np.array([self.x_st, 0.0, 0.0])

    def _sole_pose(self, q: np.ndarray) -> pin.SE3:
        pin.forwardKinematics(self.model, self.data, q)
        return self.data.oMi[self._ankle] * self._sole

    # --- constraints -------------------------------------------------------

    def _close(self, target: pin.SE3) -> None:
        m = self.model
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, m, self._ankle, self._sole, 0, target,
                                      pin.ReferenceFrame.LOCAL)
        cm.m_baumgarte_parameters.Kp = self.kp
        cm.m_baumgarte_parameters.Kd = self.kd
        self.cms = pin.StdVec_RigidConstraintModel()
        self.cms.append(cm)
        self.cds = pin.StdVec_RigidConstraintData()
        self.cds.append(cm.createData())
        pin.initConstraintDynamics(m, self.data, self.cms, self.cds)
        self.contact = target

    def _planar_residual(self, q: np.ndarray, target: np.ndarray, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Residual (x, z, pitch)[rows] of the swing sole vs target, and its Jacobian in q."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.framesForwardKinematics(m, d, q)
        pose = d.oMi[self._ankle] * self._sole
        pitch = math.atan2(pose.rotation[0, 2], pose.rotation[0, 0])
        res = np.array([pose.translation[0], pose.translation[2], pitch]) - target
        J6 = pin.getJointJacobian(m, d, self._ankle, pin.LOCAL_WORLD_ALIGNED)
        r = pose.translation - d.oMi[self._ankle].translation
        lin = J6[:3] - np.cross(r, J6[3:].T).T  # velocity of the sole point
        J = np.stack([lin[0], lin[2], J6[4]])
        return res[rows], J[rows]

    def _project(self, target: np.ndarray, rows: list[int]) -> float:
        """Move q (mass weighted, min norm) so the swing sole meets target on ``rows``; return |dq| max."""
        q0 = self.q.copy()
        for _ in range(20):
            res, J = self._planar_residual(self.q, target, rows)
            if np.max(np.abs(res)) < 1e-14:
                break
            M = pin.crba(self.model, self.data, self.q)
            M = np.triu(M) + np.triu(M, 1).T
            MiJt = np.linalg.solve(M, J.T)
            self.q = self.q - MiJt @ np.linalg.solve(J @ MiJt, res)
        _, J = self._planar_residual(self.q, target, [0, 1, 2])
        if rows == [0, 1, 2]:
            M = pin.crba(self.model, self.data, self.q)
            M = np.triu(M) + np.triu(M, 1).T
            MiJt = np.linalg.solve(M, J.T)
            self.v = self.v - MiJt @ np.linalg.solve(J @ MiJt, J @ self.v)
        return float(np.max(np.abs(self.q - q0)))

    def touchdown(self) -> dict[str, float]:
        """Put the landing sole flat on the floor, then the plastic impact (see the module docstring)."""
        res, _ = self._planar_residual(self.q, np.zeros(3), [0, 1, 2])
        x_land = res[0]
        height, pitch = res[1], res[2]
        com0 = self.world_com()
        self._project(np.array([x_land, 0.0, 0.0]), [1, 2])
        shift = float(np.max(np.abs(self.world_com() - com0)))
        # impact on the walker model (base = stance sole, held) with both soles constrained
        w, wd = self.walker, self.wdata
        qw, vw = self.state()
        M = pin.crba(w, wd, qw)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeJointJacobians(w, wd, qw)
        pin.framesForwardKinematics(w, wd, qw)
        J = np.vstack([pin.getFrameJacobian(w, wd, w.getFrameId(n), pin.LOCAL_WORLD_ALIGNED)[[0, 2, 4]]
                       for n in ("stance_sole", "swing_sole")])
        MiJt = np.linalg.solve(M, J.T)
        impulse = -np.linalg.solve(J @ MiJt, J @ vw)
        v_plus = vw + MiJt @ impulse
        e0, e1 = 0.5 * vw @ M @ vw, 0.5 * v_plus @ M @ v_plus
        P = wd.oMf[w.getFrameId("swing_sole")].translation
        S = wd.oMf[w.getFrameId("stance_sole")].translation

        def momentum(v: np.ndarray) -> float:
            pin.computeCentroidalMomentum(w, wd, qw, v)
            hg = wd.hg
            c = wd.com[0]
            return float(hg.angular[1] + np.cross(c - P, hg.linear)[1])

        L0, L1 = momentum(vw), momentum(v_plus)
        st, sw = impulse[:3], impulse[3:]
        # moment about P of the stance impulse (Fx, Fz at S plus its couple), and the landing couple
        st_moment = st[2] + ((S - P)[2] * st[0] - (S - P)[0] * st[1])
        pin.forwardKinematics(w, wd, qw, v_plus)
        self.v = v_plus[3:]
        land_v = pin.getFrameVelocity(w, wd, w.getFrameId("swing_sole"), pin.LOCAL_WORLD_ALIGNED).vector
        sole = self._sole_pose(self.q)
        self._close(pin.SE3(np.eye(3), np.array([sole.translation[0], sole.translation[1], 0.0])))
        self.in_double = True
        return {"landing_height": float(height), "landing_pitch": float(pitch), "touchdown_com_shift": shift,
                "energy_lost": float(e0 - e1), "impulse_stance": st.tolist(), "impulse_landing": sw.tolist(),
                "momentum_change": L1 - L0, "stance_impulse_moment": float(st_moment),
                "landing_impulse_moment": float(sw[2]), "landing_speed_after": float(np.max(np.abs(land_v))),
                "normal_impulses_ok": bool(min(st[1], sw[1]) >= -self.impulse_tolerance)}

    def lift_off(self) -> None:
        """The swing-labelled foot leaves the floor (after the initial standing phase)."""
        self.contact, self.in_double = None, False

    def exchange(self) -> dict[str, float]:
        """Support passes to the front foot: close the chain exactly, then relabel (mirror map)."""
        t = self.contact.translation
        fix = self._project(np.array([t[0], 0.0, 0.0]), [0, 1, 2])
        before = self.world_com()
        x_new = float(self.x_st + t[0])
        self.q, self.v = mirror_q(self.q), mirror_q(self.v)
        self.x_st = x_new
        after = self.world_com()
        self.contact, self.in_double = None, False
        return {"com_jump": float(np.max(np.abs(after - before))), "closure_fix": fix}

    # --- dynamics ----------------------------------------------------------

    def _acc(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if self.contact is None:
            return pin.aba(self.model, self.data, q, v, tau)
        return pin.constraintDynamics(self.model, self.data, q, v, tau, self.cms, self.cds, self.prox)

    def closure_error(self) -> float:
        if self.contact is None:
            return math.nan
        pose = self._sole_pose(self.q)
        err = pin.log6(self.contact.inverse() * pose).vector
        return float(np.max(np.abs(err)))

    def _feet(self, tau: np.ndarray) -> dict:
        """Forces and CoPs of both feet at the start of the hold."""
        m, d = self.model, self.data
        a = self._acc(self.q, self.v, tau)
        sw_f = np.zeros(3)
        sw_m = np.zeros(3)
        if self.contact is not None:
            lam = np.array(d.lambda_c)
            R = self._sole_pose(self.q).rotation
            sw_f, sw_m = R @ lam[:3], R @ lam[3:]
            pos = self._sole_pose(self.q).translation
            sw_m = sw_m + np.cross(pos, sw_f)
        force, moment = ground_wrench(m, d, self.q, self.v, a)
        st_f, st_m = force - sw_f, moment - sw_m
        fz = np.array([st_f[2], sw_f[2]])
        fx = np.array([st_f[0], sw_f[0]])
        cop = np.array([-st_m[1] / st_f[2] if st_f[2] > 0 else math.nan,
                        -sw_m[1] / sw_f[2] if sw_f[2] > 0 else math.nan]) + self.x_st
        return {"fz": fz, "fx": fx, "cop": cop, "a": a}

    def step(self, tau: np.ndarray, contacts: np.ndarray, share: float) -> dict:
        m, d = self.model, self.data
        tau = np.asarray(tau, float)
        pin.framesForwardKinematics(m, d, self.q)
        fr = self._frames
        soles = np.array([[d.oMf[fr["stance_heel"]].translation[0], d.oMf[fr["stance_toe"]].translation[0]],
                          [d.oMf[fr["swing_heel"]].translation[0], d.oMf[fr["swing_toe"]].translation[0]]]) + self.x_st
        sw_rot = d.oMf[fr["swing_heel"]].rotation
        pitch = np.array([0.0, math.atan2(sw_rot[0, 2], sw_rot[0, 0])])
        trunk_pitch = float(np.sum(self.q[:3]))
        closure = self.closure_error()
        feet = self._feet(tau)
        fz, fx, cop = feet["fz"], feet["fx"], feet["cop"]
        total = float(np.nansum(cop * np.where(fz > 0, fz, 0)) / fz[fz > 0].sum()) if (fz > 0).any() else math.nan
        loaded = [0, 1] if self.contact is not None else [0]
        cause = ""
        for i in loaded:
            name = ("stance", "swing")[i]
            if fz[i] < -self.force_tolerance:
                cause = f"{name} foot pulls on the floor (F_z = {fz[i]:.3g} N)"
            elif fz[i] > self.force_tolerance and not soles[i, 0] <= cop[i] <= soles[i, 1]:
                cause = f"{name} foot's CoP {cop[i]:.4f} m outside its sole [{soles[i, 0]:.4f}, {soles[i, 1]:.4f}]"
            elif abs(fx[i]) > self.friction * max(fz[i], 0.0) + self.force_tolerance:
                cause = f"{name} foot slips (|F_x| {abs(fx[i]):.3g} N > {self.friction:g} F_z)"
            if cause:
                break
        # integrate the hold: RK4 over substeps, torque held
        h = self.dt / self.substeps
        clearance = math.inf
        q, v = self.q, self.v
        for _ in range(self.substeps):
            k1v = v
            k1a = self._acc(q, v, tau)
            q2, v2 = q + 0.5 * h * k1v, v + 0.5 * h * k1a
            k2a = self._acc(q2, v2, tau)
            q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * k2a
            k3a = self._acc(q3, v3, tau)
            q4, v4 = q + h * v3, v + h * k3a
            k4a = self._acc(q4, v4, tau)
            q = q + h / 6 * (k1v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
            if self.contact is None:
                pin.framesForwardKinematics(m, d, q)
                clearance = min(clearance, d.oMf[fr["swing_heel"]].translation[2], d.oMf[fr["swing_toe"]].translation[2])
        self.q, self.v = q, v
        touch = self.contact is None and clearance < -self.scuff_tolerance
        fallen = bool(cause) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)))
        return {"soles": soles, "pitch": pitch, "fz": fz, "cop": cop, "total_cop": total,
                "swing_clearance": float(clearance) if math.isfinite(clearance) else math.nan,
                "swing_touch": bool(touch), "swing_depth": float(max(0.0, -clearance)) if math.isfinite(clearance) else 0.0, "trunk_pitch": trunk_pitch, "fallen": fallen, "fall_offset": 0.0,
                "tipped": fallen, "cause": cause or ("non-finite state" if fallen else ""), "closure": closure}
