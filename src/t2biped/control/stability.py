"""Linear stability of the sampled joint-control loop about the plan.

Linearize the discrete plant x(k+1) = f(x(k), tau(k)) (torque held over T)
about a planned state and its feed-forward torque, F = df/dx, G = df/dtau
(analytic, :meth:`t2biped.dynamics.process.BipedProcess.jacobian`), and close it
with a linear law on the tracking error e = x - x_plan:

* state feedback tau - tau_0 = -K e (computed torque linearizes to
  K = -[dtau/dq - M Kp, dtau/dv - M Kv] from RNEA's derivatives);
* PID: tau(k) - tau_0 = -[Kp, Kd] e(k) + Ki z(k) with z(k) = z(k-1) - T e_q(k)
  (the integral updated before use, as :class:`t2biped.control.joint.PID` does).

The loop is locally stable iff the spectral radius of the closed-loop
matrix is below 1. This is how we show that computed torque (radius about
0.86 along the default gait) is stable at T = 0.025 s while every
independent-joint PID we found is not (see the README).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from ..dynamics.process import BipedProcess
from ..robot.model import mass_matrix
from .joint import PID, ComputedTorqueGains

__all__ = ["spectral_radius", "linearize", "computed_torque_radius", "pid_radius", "search_pid_gains"]


def spectral_radius(matrix: np.ndarray) -> float:
    """Largest eigenvalue modulus."""
    return float(np.abs(np.linalg.eigvals(matrix)).max())


def linearize(process: BipedProcess, x: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, G) = (df/dx, df/dtau) of one sample about (x, tau)."""
    return process.jacobian(x, tau)


def computed_torque_radius(process: BipedProcess, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                           gains: ComputedTorqueGains = ComputedTorqueGains()) -> float:
    """Spectral radius of the sampled computed-torque loop about (q, v, a) of the plan."""
    model = process.model
    data = model.createData()
    tau0 = pin.rnea(model, data, q, v, a)
    F, G = linearize(process, np.concatenate([q, v]), tau0)
    dtau_dq, dtau_dv, _ = pin.computeRNEADerivatives(model, data, q, v, a)
    M = mass_matrix(model, data, q)
    K = -np.hstack([dtau_dq - gains.kp * M, dtau_dv - gains.kv * M])
    return spectral_radius(F - G @ K)


def pid_radius(process: BipedProcess, q: np.ndarray, v: np.ndarray, a: np.ndarray, pid: PID) -> float:
    """Spectral radius of the sampled independent-joint PID loop (with the
    plan's feed-forward torque) about (q, v, a) of the plan."""
    model = process.model
    n = model.nv
    tau0 = pin.rnea(model, model.createData(), q, v, a)
    F, G = linearize(process, np.concatenate([q, v]), tau0)
    # PID.__call__ adds the new error to the integral before using it:
    # tau_k = -(kp + ki T) e_k - kd ev_k + ki z_{k-1}, z_k = z_{k-1} - T e_k.
    K = np.hstack([np.diag(pid.kp + pid.ki * pid.dt), np.diag(pid.kd)])
    top = np.hstack([F - G @ K, G @ np.diag(pid.ki)])
    bottom = np.hstack([-pid.dt * np.eye(n), np.zeros((n, n)), np.eye(n)])
    return spectral_radius(np.vstack([top, bottom]))


def search_pid_gains(process: BipedProcess, plan, samples: tuple[int, ...] = (0, 10, 20, 30, 40),
                     restarts: int = 12, seed: int = 0) -> tuple[float, PID]:
    """Local search for the independent-joint PID (18 gains, in log space) with
    the smallest worst-case spectral radius over the given plan samples:
    Nelder-Mead from the default gains, then Powell from random restarts
    around the best point. Returns (radius, pid). Measured on the default
    robot and gait: 1.076, i.e. no stabilizing gains were found.
    """

    dt = process.dt
    points = [(plan.q[k], plan.qd[k], plan.qdd[k]) for k in samples]

    def make(log_gains: np.ndarray) -> PID:
        kp, kd, ki = np.exp(log_gains).reshape(3, -1)
        return PID(kp=kp, ki=ki, kd=kd, dt=dt)

    def worst(log_gains: np.ndarray) -> float:
        pid = make(log_gains)
        return max(pid_radius(process, q, v, a, pid) for q, v, a in points)

    start = PID.from_model(process.model, plan.q[0], dt)
    x0 = np.log(np.concatenate([start.kp, start.kd, start.ki]))
    best = minimize(worst, x0, method="Nelder-Mead", options={"maxiter": 20000, "maxfev": 20000})
    rng = np.random.default_rng(seed)
    for _ in range(restarts):
        trial = minimize(worst, best.x + rng.normal(size=best.x.shape), method="Powell",
                         options={"maxiter": 20000, "xtol": 1e-4, "ftol": 1e-7})
        if trial.fun < best.fun:
            best = trial
    return float(best.fun), make(best.x)
