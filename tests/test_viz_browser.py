"""Meshcat replay in a real browser: headless Chromium renders the exported page
from disk, offline, and the server's page live; the screenshot shows the true
robot's colour and the estimated robot's colour where the camera puts them.

Expected regions come from a pinhole model of three.js' camera with the
camera position, field of view and scene shift decoded from the page, and
the trunk placements from the stance-rooted model's forward kinematics.
"""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from PIL import Image

from t2biped.robot.model import stance_model
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.viz import export_html, replay
from t2biped.viz.browser import find_chromium, screenshot
from t2biped.viz.demo import demo_record

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium on this machine (Debian: apt-get install chromium; .ci/run installs it)")

SIZE = (800, 600)
N, DT = 41, 0.025
#: The estimate leans 0.45 rad further at the stance ankle: its trunk is
#: about 0.12 m from the true one, well apart on screen.
LEAN = np.array([0.45, 0, 0, 0, 0, 0])


def decode(text: str) -> list[dict]:
    match = re.search(r'<script type="application/json" id="t2biped-commands">(.*?)</script>', text, re.S)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in json.loads(match.group(1))]


def camera_of(commands: list[dict]) -> tuple[np.ndarray, float, np.ndarray]:
    """(camera position in the world, vertical fov in deg, scene-root translation)."""
    (pos,) = [c["value"] for c in commands if c["type"] == "set_property"
              and c["path"] == "/Cameras/default/rotated/<object>" and c["property"] == "position"]
    (cam,) = [c["object"]["object"] for c in commands if c["type"] == "set_object"
              and c["path"] == "/Cameras/default/rotated"]
    (root,) = [c["matrix"] for c in commands if c["type"] == "set_transform" and c["path"] == "/t2biped"]
    a, b, c = pos  # the "rotated" frame is the world turned +90 deg about x
    return np.array([a, -c, b]), float(cam["fov"]), np.array(root[12:15])


def project(points: np.ndarray, camera: np.ndarray, fov: float, size=SIZE) -> np.ndarray:
    """Pixels of world points for a camera at ``camera`` looking at the origin, z up."""
    w, h = size
    forward = -camera / np.linalg.norm(camera)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.atleast_2d(points) - camera
    depth = rel @ forward
    t = math.tan(math.radians(fov) / 2)
    x = (rel @ right) / (depth * t * w / h)
    y = (rel @ up) / (depth * t)
    return np.column_stack([(x + 1) / 2 * w, (1 - y) / 2 * h])


def trunk_points(x: np.ndarray, height: float = 0.8) -> np.ndarray:
    """World points on the trunk's axis at ``height`` of its length, every sample."""
    model = stance_model(DEFAULT_PARAMS)
    data = model.createData()
    joint = model.getJointId("stance_hip")
    local = np.array([0.0, 0.0, height * DEFAULT_PARAMS.trunk_length])
    out = []
    for row in x:
        pin.forwardKinematics(model, data, row[:6])
        out.append(data.oMi[joint].act(local))
    return np.array(out)


def is_true_colour(rgb: np.ndarray) -> np.ndarray:
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (b - r > 0.25) & (b - g > 0.12)


def is_estimate_colour(rgb: np.ndarray) -> np.ndarray:
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r - b > 0.15) & (r - g > 0.06)


def region(rgb: np.ndarray, pixels: np.ndarray, pad: int = 6) -> np.ndarray:
    """The pixels of the box around every projected sample (all frames: the
    shot may be taken at any moment of the animation)."""
    (x0, y0), (x1, y1) = pixels.min(axis=0) - pad, pixels.max(axis=0) + pad
    assert 0 <= x0 and x1 < SIZE[0] and 0 <= y0 and y1 < SIZE[1], "region off screen"
    return rgb[int(y0):int(y1) + 1, int(x0):int(x1) + 1]


def check_shot(png, record, commands) -> dict[str, float]:
    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=float) / 255.0
    assert rgb.shape == (SIZE[1], SIZE[0], 3)
    assert rgb.std() > 0.05, "blank canvas"
    camera, fov, shift = camera_of(commands)
    true_px = project(trunk_points(record.x_true) + shift, camera, fov)
    est_px = project(trunk_points(record.x_est) + shift, camera, fov)
    assert np.linalg.norm(true_px.mean(0) - est_px.mean(0)) > 40, "robots overlap on screen"
    at_true, at_est = region(rgb, true_px), region(rgb, est_px)
    # The wireframe's edges run along the trunk's outline: look at its whole length.
    est_outline = np.vstack([project(trunk_points(record.x_est, h) + shift, camera, fov) for h in (0.05, 0.5, 0.95)])
    at_est_outline = region(rgb, est_outline, pad=10)
    # The estimate is an orange wireframe: at its trunk, the coloured (saturated) pixels are its
    # edges, and they are orange; the rest is the grey scene showing through.
    coloured = (at_est_outline.max(axis=-1) - at_est_outline.min(axis=-1)) > 0.1
    fractions = {
        "true colour at the true trunk": is_true_colour(at_true).mean(),
        "estimate colour at the estimated trunk": is_estimate_colour(at_est_outline[coloured]).mean(),
        "coloured pixels at the estimated trunk": coloured.mean(),
        "estimate colour at the true trunk": is_estimate_colour(at_true).mean(),
        "true colour at the estimated trunk": is_true_colour(at_est).mean(),
    }
    assert fractions["true colour at the true trunk"] > 0.6, fractions
    assert fractions["estimate colour at the estimated trunk"] > 0.6, fractions
    assert fractions["coloured pixels at the estimated trunk"] > 0.02, fractions  # edges are drawn
    assert fractions["estimate colour at the true trunk"] < 0.1, fractions
    assert fractions["true colour at the estimated trunk"] < 0.1, fractions
    # Both colours are rare elsewhere: they are the robots', not the scene's.
    assert is_true_colour(rgb).mean() < 0.2 and is_estimate_colour(rgb).mean() < 0.2
    return fractions


@pytest.fixture(scope="module")
def record():
    return demo_record(N, DT, sway=0.15, estimate_offset=LEAN, drift=0.0)


def test_exported_page_renders_both_robots_offline(record, tmp_path):
    page = export_html(record, tmp_path / "replay.html")
    png = screenshot(page, tmp_path / "replay.png", size=SIZE, budget_ms=1500, offline=True)
    check_shot(png, record, decode(page.read_text()))


def test_live_server_page_renders_both_robots(record, tmp_path):
    vis = replay(record)
    try:
        png = screenshot(vis.url(), tmp_path / "live.png", size=SIZE, budget_ms=2500)
        # The same scene, so the same camera: decode it from the offline page.
        commands = decode(export_html(record, tmp_path / "same.html").read_text())
        check_shot(png, record, commands)
    finally:
        vis.close()
