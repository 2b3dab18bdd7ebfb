"""Replay of a contact run: the true robot is drawn on its (tipped) stance sole."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from t2biped.robot.mjcf import generate_mjcf
from t2biped.robot.params import DEFAULT_PARAMS as P
from t2biped.viz.errors import ReplayError
from t2biped.viz.record import prepare_run
from t2biped.viz.scene import _Geometry

#: MuJoCo body -> (trunk-rooted link, that link's frame origin in the body frame).
BODIES = {
    "stance_foot": ("l_foot", (0, 0, 0)),
    "stance_shank": ("l_shank", (0, 0, P.shank_length)),  # frame at the knee, not the ankle
    "stance_thigh": ("l_thigh", (0, 0, P.thigh_length)),  # frame at the hip, not the knee
    "trunk": ("trunk", (0, 0, 0)),
    "swing_thigh": ("r_thigh", (0, 0, 0)),
    "swing_shank": ("r_shank", (0, 0, 0)),
    "swing_foot": ("r_foot", (0, 0, 0)),
}


def _record(x, foot_pose=None):
    n = len(x)
    arrays = {"t": np.arange(n) * 0.025, "x_true": x, "x_est": x, "zmp_true": np.zeros((n, 2)),
              "zmp_believed": np.zeros((n, 2))}
    if foot_pose is not None:
        arrays["foot_pose"] = foot_pose
    return SimpleNamespace(arrays=arrays, config={"dt": 0.025}, meta={})


def test_replayed_links_are_the_mujoco_bodies(rng):
    m = mujoco.MjModel.from_xml_string(generate_mjcf())
    d = mujoco.MjData(m)
    states, poses, bodies = [], [], []
    for base in ((0.0, 0.0, 0.0), (0.012, 0.004, 0.25), (-0.03, 0.02, -0.4)):
        q = rng.uniform(-0.8, 0.8, 6)
        d.qpos[:] = np.r_[base, q]
        mujoco.mj_kinematics(m, d)
        states.append(np.r_[q, np.zeros(6)])
        poses.append(d.qpos[:3].copy())
        bodies.append({name: (d.xpos[m.body(name).id].copy(), d.xmat[m.body(name).id].reshape(3, 3).copy())
                       for name in BODIES})
    run = prepare_run(_record(np.array(states), np.array(poses)))
    geometry = _Geometry(run)
    flat = _Geometry(prepare_run(_record(np.array(states))))
    for k, body_poses in enumerate(bodies):
        for name, (link, offset) in BODIES.items():
            pos, rot = body_poses[name]
            drawn = geometry.true[link][k]
            assert np.allclose(drawn[:3, :3], rot, atol=1e-12), (k, name)
            assert np.allclose(drawn[:3, 3], pos + rot @ np.array(offset), atol=1e-12), (k, name)
            # The estimate is drawn where the controller believes it: foot flat.
            assert np.allclose(geometry.est[link][k], flat.est[link][k])
    assert not np.allclose(geometry.true["trunk"][1], flat.true["trunk"][1])
    assert np.allclose(geometry.true["trunk"][0], flat.true["trunk"][0])


def test_bad_foot_pose_is_named():
    x = np.zeros((3, 12))
    with pytest.raises(ReplayError, match="'foot_pose' has shape"):
        prepare_run(_record(x, np.zeros((3, 2))))
    with pytest.raises(ReplayError, match="'foot_pose' has non-finite"):
        prepare_run(_record(x, np.full((3, 3), np.nan)))
