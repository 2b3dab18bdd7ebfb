"""Joint controllers: computed torque (the paper's eq. 33) and the
independent-joint PID baseline.

Both act on the controller's belief of the state (a measurement or an
estimate), never on the true state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ParameterError
from ..robot.model import as_vector, mass_matrix


def _gain(value: float | np.ndarray, n: int, name: str) -> np.ndarray:
    gain = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(gain)) or np.any(gain < 0):
        raise ParameterError(f"{name} must be finite and >= 0, got {value!r}")
    return gain


@dataclass(frozen=True)
class ComputedTorqueGains:
    """Gains of eq. (33); the paper gives none.

    Defaults: Kp = 100 s^-2, Kv = 20 s^-1, i.e. each joint's error obeys
    e'' + Kv e' + Kp e = 0, critically damped at 10 rad/s, about a twelfth
    of the 40 Hz sample rate's Nyquist frequency (2 pi / (2 T) = 126 rad/s);
    the linearized sampled loop has spectral radius 0.86 along the gait
    (:mod:`t2biped.control.stability`).
    """

    kp: float = 100.0
    kv: float = 20.0

    def __post_init__(self) -> None:
        _gain(self.kp, 1, "ComputedTorqueGains.kp")
        _gain(self.kv, 1, "ComputedTorqueGains.kv")


def computed_torque(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                    q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray,
                    gains: ComputedTorqueGains = ComputedTorqueGains()) -> np.ndarray:
    """Eq. (33): tau = M(q)[qdd_d + Kv (qd_d - qd) + Kp (q_d - q)] + h(q, qd) (N m).

    q, v are the controller's belief (measured or estimated); M and
    h = C(q, qd) qd + G(q) come from Pinocchio's CRBA and RNEA at that belief.
    """
    n = model.nv
    q, v = as_vector(q, n, "q"), as_vector(v, n, "v")
    q_d, v_d, a_d = as_vector(q_d, n, "q_d"), as_vector(v_d, n, "v_d"), as_vector(a_d, n, "a_d")
    a_cmd = a_d + gains.kv * (v_d - v) + gains.kp * (q_d - q)
    # rnea(q, v, a_cmd) = M a_cmd + h in one pass; crba is kept for clarity of eq. 33
    return mass_matrix(model, data, q) @ a_cmd + pin.rnea(model, data, q, v, np.zeros(n))


def _triangles(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The masks np.triu uses for k = 0 and k = 1 (n x n)."""
    rows, cols = np.indices((n, n))
    return cols >= rows, cols >= rows + 1


def _computed_torque_unchecked(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                               q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray, kp: float, kv: float,
                               triangles: tuple[np.ndarray, np.ndarray], zeros: np.ndarray) -> np.ndarray:
    """:func:`computed_torque` without the input checks, for the loop's hot path: the same
    operations on finite float (nv,) arrays; ``triangles`` = :func:`_triangles` (nv) and ``zeros``
    (nv,) made once by the caller. M is symmetrized as :func:`~t2biped.robot.model.mass_matrix` does
    (``np.triu`` is ``np.where`` on these masks)."""
    a_cmd = a_d + kv * (v_d - v) + kp * (q_d - q)
    M = pin.crba(model, data, q)
    upper, strict = triangles
    M = np.where(upper, M, 0.0) + np.where(strict, M, 0.0).T
    return M @ a_cmd + pin.rnea(model, data, q, v, zeros)


@dataclass(frozen=True)
class PIDGains:
    """Independent-joint PID gains, set per joint from the robot's inertia.

    Each joint j gets Kp_j = I_j wn^2, Kd_j = 2 zeta wn I_j, Ki_j = Kp_j wi,
    where I_j = 1 / (M(q0)^-1)_jj at the initial planned pose: the inertia
    the joint sees when the others move freely. wn = 10 rad/s and zeta = 1
    match the computed-torque loop; the integral corner is wi = 2 rad/s.

    ``feedforward``: add the plan's inverse-dynamics torque
    tau_ff(k) = RNEA(q_d(k), qd_d(k), qdd_d(k)), computed once from the
    plan, never from the measured state; the feedback itself uses no model.
    Why: measured, no feedback-only independent-joint PID we tried keeps
    this robot up at T = 0.025 s. Its joints see very different inertias
    with the others locked (M_jj) and free (1 / (M^-1)_jj, 17x smaller at
    the stance ankle): gains stiff enough to hold the heavy trunk up on the
    stance ankle (an inverted pendulum, m g l ~ 4 N m/rad) make the light
    modes unstable under the zero-order hold, and gains the hold tolerates
    let the robot fall.
    """

    natural_frequency: float = 10.0
    damping_ratio: float = 1.0
    integral_frequency: float = 2.0
    feedforward: bool = True

    def __post_init__(self) -> None:
        for name in ("natural_frequency", "damping_ratio", "integral_frequency"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ParameterError(f"PIDGains.{name} must be finite and >= 0, got {value!r}")
        if not isinstance(self.feedforward, bool):
            raise ParameterError(f"PIDGains.feedforward must be a bool, got {self.feedforward!r}")


class PID:
    """Independent-joint PID on the tracking error, integral by the rectangle rule.

    tau_j = tau_ff,j + Kp_j e_j + Ki_j sum_k e_j(k) T + Kd_j (qd_d,j - qd_j),  e = q_d - q.
    """

    def __init__(self, kp: np.ndarray, ki: np.ndarray, kd: np.ndarray, dt: float):
        self.kp, self.ki, self.kd = (np.asarray(g, dtype=float) for g in (kp, ki, kd))
        n = self.kp.shape[0]
        for name, g in (("kp", self.kp), ("ki", self.ki), ("kd", self.kd)):
            _gain(g, n, f"PID.{name}")
        if not dt > 0:
            raise ParameterError(f"PID dt must be > 0, got {dt!r}")
        self.dt = float(dt)
        self.integral = np.zeros(n)

    @classmethod
    def from_model(cls, model: pin.Model, q0: np.ndarray, dt: float,
                   gains: PIDGains = PIDGains()) -> "PID":
        """Gains scaled by the joints' effective inertias at q0 (see :class:`PIDGains`)."""
        inertia = 1.0 / np.diag(np.linalg.inv(mass_matrix(model, model.createData(), q0)))
        wn, zeta, wi = gains.natural_frequency, gains.damping_ratio, gains.integral_frequency
        kp = inertia * wn**2
        return cls(kp=kp, ki=kp * wi, kd=inertia * 2 * zeta * wn, dt=dt)

    def reset(self) -> None:
        self.integral[:] = 0.0

    def __call__(self, q: np.ndarray, v: np.ndarray, q_d: np.ndarray, v_d: np.ndarray,
                 tau_ff: np.ndarray | float = 0.0) -> np.ndarray:
        n = self.kp.shape[0]
        return self._unchecked(as_vector(q, n, "q"), as_vector(v, n, "v"), as_vector(q_d, n, "q_d"),
                               as_vector(v_d, n, "v_d"), tau_ff)

    def _unchecked(self, q: np.ndarray, v: np.ndarray, q_d: np.ndarray, v_d: np.ndarray,
                   tau_ff: np.ndarray | float = 0.0) -> np.ndarray:
        """The PID step on finite float (n,) arrays, unchecked (the loop's hot path)."""
        error = q_d - q
        self.integral += error * self.dt
        rate_error = v_d - v
        return tau_ff + self.kp * error + self.ki * self.integral + self.kd * rate_error


def feedforward_torques(model: pin.Model, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray) -> np.ndarray:
    """Inverse-dynamics torque of a planned trajectory, one row per sample (N m)."""
    data = model.createData()
    return np.array([pin.rnea(model, data, q, v, a) for q, v, a in zip(q_d, v_d, a_d)])
