"""A synthetic run record, to try the replay without running the simulator.

The motion is a smooth sway of a single-support pose (the one ``t2biped
info`` uses); the "estimate" is the truth plus a constant error and a
seeded random walk, so that the two robots visibly part. Every array is
consistent with the stance-rooted model: torques by inverse dynamics,
ZMPs from :func:`t2biped.robot.zmp.zmp` on the true and on the estimated state.
Not a walking step: for the real thing, replay a file from ``t2biped run``.
"""

from __future__ import annotations

import numpy as np

from ..records.run_files import RunRecord
from ..robot.model import inverse_dynamics, landmarks, stance_model
from ..robot.params import DEFAULT_PARAMS, BipedParams
from ..robot.zmp import margin, zmp

__all__ = ["POSE", "SWAY", "demo_record"]

#: Pose and sway amplitude (rad) of the stance-rooted joints.
POSE = np.array([0.05, -0.3, 0.25, -0.3, 0.6, -0.3])
SWAY = np.array([0.1, 0.0, 0.0, 0.3, 0.2, 0.0])


def demo_record(n_samples: int = 41, dt: float = 0.025, *, sway: float = 1.0, period: float = 1.0,
                estimate_offset: np.ndarray | None = None, drift: float = 0.01, seed: int = 0,
                params: BipedParams | None = None):  # -> t2biped.records.run_files.RunRecord
    """A :class:`t2biped.records.run_files.RunRecord` of a swaying biped and a drifting estimate.

    ``sway`` scales the motion, of ``period`` s; ``estimate_offset`` (6,) is added to the
    estimated joint angles; ``drift`` is the step std (rad) of the random
    walk added on top.
    """

    p = DEFAULT_PARAMS if params is None else params
    model = stance_model(p)
    data = model.createData()
    t = np.arange(n_samples) * dt
    omega = 2.0 * np.pi / period
    s, c = np.sin(omega * t)[:, None], np.cos(omega * t)[:, None]
    amp = sway * SWAY
    q, qd, qdd = POSE + amp * s, amp * omega * c, -amp * omega**2 * s
    x_true = np.hstack([q, qd])
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, drift, (n_samples, 6)), axis=0)
    offset = np.zeros(6) if estimate_offset is None else np.asarray(estimate_offset, dtype=float)
    x_est = np.hstack([q + offset + walk, qd])
    tau = np.array([inverse_dynamics(model, data, q[k], qd[k], qdd[k]) for k in range(n_samples)])
    zmp_true = np.array([zmp(model, data, q[k], qd[k], qdd[k]) for k in range(n_samples)])
    zmp_believed = np.array([zmp(model, data, x_est[k, :6], x_est[k, 6:], qdd[k]) for k in range(n_samples)])
    marks = landmarks(model, data, q[0])
    heel, toe = float(marks["heel"][0]), float(marks["toe"][0])
    hip_x = np.array([landmarks(model, data, qk)["hip"][0] for qk in q])
    arrays = {
        "t": t, "x_true": x_true, "y_meas": x_true, "x_est": x_est, "x_prior": x_est,
        "x_ref": x_true, "tau": tau, "zmp_true": zmp_true, "zmp_believed": zmp_believed,
        "margin": margin(zmp_true[:, 0], heel, toe),
        # The upright-trunk target (trunk centroid over the hip), a little ahead.
        "trunk_target": hip_x + 0.01,
    }
    config = {"dt": dt, "source": "t2biped.viz.demo", "biped": p.to_dict()}
    meta = {"heel_x": heel, "toe_x": toe, "dt": dt}
    return RunRecord(arrays=arrays, config=config, seed=seed, meta=meta)
