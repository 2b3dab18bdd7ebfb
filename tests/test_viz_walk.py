"""Replay of a preview walk: both feet on the floor in double support and the support polygon.

The page's commands are decoded from scratch (regex, base64, msgpack); the
polygon is checked against the soles found by the stance model's own
forward kinematics of the recorded joint angles, not against the record's
``support`` array the replay draws from.
"""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from t2biped.gaits.paper_step import GaitParams
from t2biped.records.run_files import save_run
from t2biped.robot.model import stance_model
from t2biped.robot.params import DEFAULT_PARAMS as P
from t2biped.sim import SimConfig, simulate
from t2biped.viz.cli import main as replay_cli


def _clips(text: str) -> dict[str, dict]:
    match = re.search(r'<script type="application/json" id="t2biped-commands">(.*?)</script>', text, re.S)
    assert match, "no embedded command list in the page"
    commands = [umsgpack.unpackb(base64.b64decode(blob)) for blob in json.loads(match.group(1))]
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    return {a["path"]: a["clip"] for a in anim["animations"]}


def _track(clip: dict, name: str) -> np.ndarray:
    (found,) = [t for t in clip["tracks"] if t["name"] == "." + name]
    return np.array([key["value"] for key in found["keys"]])


@pytest.fixture(scope="module", params=["rigid", "mujoco"])
def page(request, tmp_path_factory):
    rec = simulate(SimConfig(controller="ctc", estimator="none", process_noise=0.0, measurement_noise=0.0,
                             plant=request.param, gait_name="preview", gait=GaitParams(steps=2)), 0)
    folder = tmp_path_factory.mktemp("walk")
    path = save_run(rec, folder / "walk.npz")
    out = folder / "out.html"
    assert replay_cli([str(path), "--html", str(out)]) == 0  # `t2biped replay --html out.html walk.npz`
    return request.param, rec, _clips(out.read_text())


def _soles_by_fk(rec) -> tuple[np.ndarray, np.ndarray]:
    """[heel, toe] world x of the stance and the swing sole at every sample (stance model FK)."""
    m = stance_model()
    d = m.createData()
    st, sw = [], []
    for x, x0 in zip(rec["x_true"], rec["stance_ankle_x"]):
        pin.framesForwardKinematics(m, d, x[:6])
        st.append([d.oMf[m.getFrameId(f)].translation[0] + x0 for f in ("stance_heel", "stance_toe")])
        sw.append([d.oMf[m.getFrameId(f)].translation[0] + x0 for f in ("swing_heel", "swing_toe")])
    return np.array(st), np.array(sw)


def test_the_support_polygon_is_the_soles_under_the_feet(page):
    plant, rec, clips = page
    base = "/t2biped/walk"
    assert {f"{base}/support", f"{base}/swing_sole"} <= set(clips)
    clip = clips[f"{base}/support"]
    centre, width = _track(clip, "position")[:, 0], _track(clip, "scale")[:, 0]
    lo, hi = centre - width / 2, centre + width / 2
    st, sw = _soles_by_fk(rec)
    double = rec["contacts"][:, 1].astype(bool)
    assert double.any() and (~double).any()
    want_lo = np.where(double, np.minimum(st[:, 0], sw[:, 0]), st[:, 0])
    want_hi = np.where(double, np.maximum(st[:, 1], sw[:, 1]), st[:, 1])
    # the polygon is the plan's; the feet are where the controller put them: its tracking error of a
    # landing foot (the welded plant's landing x, MuJoCo's slip) is well under a millimetre
    assert np.max(np.abs(lo - want_lo)) < 5e-4 and np.max(np.abs(hi - want_hi)) < 5e-4
    # single support: exactly the stance sole (the stance frame is the sole's)
    assert np.allclose(lo[~double], st[~double, 0], atol=1e-12) and np.allclose(hi[~double], st[~double, 1],
                                                                                atol=1e-12)
    # double support after the first step: the hull is longer than one sole
    assert (width[double] > P.heel_length + P.toe_length + 0.05).any()


def test_both_feet_are_drawn_on_the_floor_in_double_support(page):
    plant, rec, clips = page
    double = rec["contacts"][:, 1].astype(bool)
    # welded: the closure (<= 1e-12 m); MuJoCo: the soft contact's 1 um penetration, and at the planned
    # touch-down sample the landing sole still 34 um up (it lands within the hold)
    tol = 1e-9 if plant == "rigid" else 1e-4
    for foot in ("l_foot", "r_foot"):
        clip = clips[f"/t2biped/walk/true/{foot}"]
        z, quat = _track(clip, "position")[:, 2], _track(clip, "quaternion")
        assert np.max(np.abs(z[double] - P.ankle_height)) < tol, foot
        pitch = 2 * np.arctan2(quat[:, 1], quat[:, 3])  # a rotation about y: (0, sin, 0, cos) of half the angle
        assert np.max(np.abs(pitch[double])) < (1e-9 if plant == "rigid" else 1e-3), foot
    # the swing sole's outline moves with the swing foot
    sole, foot = clips["/t2biped/walk/swing_sole"], clips["/t2biped/walk/true/r_foot"]
    assert np.allclose(_track(sole, "position"), _track(foot, "position"))
    # and the swing foot leaves the floor in single support (the walk is drawn, not a standing robot)
    z = _track(foot, "position")[:, 2]
    assert z[~double].max() > P.ankle_height + 0.015
