"""The replay scene: two robots, the ground, the sole, the ZMPs, the trunk target.

Drawn with plain meshcat boxes and spheres placed from the floating
(trunk-rooted) model's link placements, not with
``pinocchio.visualize.MeshcatVisualizer``: that class gives every robot
the URDF's colours and one opacity for all, and animates by sending one
transform per link per frame to a live server. Here each robot has its
own colours and opacity, and the whole motion becomes one Meshcat
animation (keyframe tracks per link), which plays with Meshcat's own
controls and survives into the standalone page.

Scene tree (every run under ``/t2biped/<label>``, runs offset in y)::

    /t2biped                 root, shifted so the look-at point is the world origin
      ground, grid           shared by all runs
      <label>/true/<link>    the true robot, opaque (animated)
      <label>/estimate/<link>  the estimated robot, an orange wireframe (animated)
      <label>/sole, sole_top   stance sole outline on the ground and on the foot
      <label>/swing_sole       the other foot's sole outline (a walk with ``support``)
      <label>/support          the support polygon on the ground (a preview walk, animated)
      <label>/zmp_true, zmp_believed   ZMP pins (animated)
      <label>/trunk_com, trunk_reference  true trunk centroid and the FLC's target (animated)

Why the root is shifted: meshcat 0.3.2's camera orbits and looks at the
world origin whatever ``/Cameras/default`` says (its OrbitControls target
is fixed and the viewer has no command to move it), so the scene is moved
to put the robot there instead. Meshcat's own grid and axes are hidden
because they stay at the true origin; the scene draws its own ground.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

from . import _quiet  # noqa: F401  (first: silences meshcat's import warning)
import meshcat
import meshcat.geometry as g
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from ..robot.model import floating_model
from ..robot.params import BipedParams
from ..robot.urdf import generate
from .errors import ReplayError
from .record import ReplayRun

#: Meshcat path of the scene's root node.
ROOT = "/t2biped"
#: Vertical field of view of the replay's camera (deg). Meshcat's default
#: (75) is a wide angle that distorts a 0.5 m robot seen from 0.5 m.
CAMERA_FOV_DEG = 40.0
#: Direction from the look-at point to the camera: from the stance side
#: (+y), a little ahead and above. From the swing side the swing leg would
#: hide the stance foot, and with it the ZMP, for most of the step; the
#: price is that the robot walks towards the left of the screen.
CAMERA_DIRECTION = np.array([0.35, 1.0, 0.45])


@dataclass(frozen=True)
class Palette:
    """Colours (0xRRGGBB) of one robot and its opacity."""

    trunk: int
    left: int
    right: int
    opacity: float = 1.0
    wireframe: bool = False
    """Draw the boxes' edges only: a robot drawn over another then leaves its colours alone."""

    def color(self, link: str) -> int:
        if link.startswith("l_"):
            return self.left
        if link.startswith("r_"):
            return self.right
        return self.trunk


#: The true robot: opaque blues (left/stance leg darker, right/swing lighter).
TRUE_PALETTE = Palette(trunk=0x2B5FD9, left=0x1D3F99, right=0x5A8AF2)
#: The estimated robot: orange wireframes. (Translucent solid boxes over the
#: true robot, which the estimate nearly covers, blended the blue into grey
#: and purple.)
ESTIMATE_PALETTE = Palette(trunk=0xFF8C1A, left=0xE06A00, right=0xFFA64D, opacity=0.9, wireframe=True)
#: Markers.
ZMP_TRUE_COLOR = 0x13A34A
ZMP_BELIEVED_COLOR = 0xD7263D
TRUNK_REFERENCE_COLOR = 0xC02BD9
TRUNK_COM_COLOR = 0x202020
SOLE_COLOR = 0x111111
#: The support polygon of a preview walk: a translucent green band on the ground.
SUPPORT_COLOR = 0x2CA02C
SUPPORT_OPACITY = 0.45
SUPPORT_THICKNESS = 0.0012
GROUND_COLOR = 0xDCDCDC
GRID_COLOR = 0xB4B4B4
BACKGROUND_TOP = [0.97, 0.97, 0.98]
BACKGROUND_BOTTOM = [0.83, 0.85, 0.88]

#: The estimated robot's boxes are this much larger (m) in every dimension:
#: a translucent shell around the true robot. Equal boxes would z-fight
#: (flickering stripes) wherever the estimate is right.
ESTIMATE_INFLATION = 0.004

ZMP_RADIUS = 0.007
TRUNK_MARKER_RADIUS = 0.007
STEM = 0.002


@dataclass(frozen=True)
class Visual:
    """One box of a link, as the URDF says: size and placement in the link frame."""

    link: str
    size: tuple[float, float, float]
    origin: np.ndarray  # 4x4


@dataclass(frozen=True)
class SceneLayout:
    """Where things went: the look-at point (world, before the root shift), the
    camera position relative to it, and each run's y offset."""

    center: np.ndarray
    camera: np.ndarray
    offsets: tuple[float, ...]


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    values = [float(v) for v in text.split()] if text else [default] * n
    if len(values) != n:
        raise ReplayError(f"URDF attribute {text!r}: expected {n} numbers")
    return values


@lru_cache(maxsize=8)
def robot_visuals(params: BipedParams) -> tuple[Visual, ...]:
    """Box visuals of the trunk-rooted URDF, one per ``<visual>``.

    The URDF generator writes boxes only; anything else would be silently
    invisible, so it is refused.
    """
    root = ET.fromstring(generate(params, root="trunk"))
    visuals = []
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            box = visual.find("geometry/box")
            if box is None:
                raise ReplayError(f"link {link.get('name')!r}: the replay draws box visuals only")
            origin = visual.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, 3)
            rpy = _floats(origin.get("rpy") if origin is not None else None, 3)
            placement = np.eye(4)
            placement[:3, :3] = pin.rpy.rpyToMatrix(*rpy)
            placement[:3, 3] = xyz
            size = tuple(_floats(box.get("size"), 3))
            visuals.append(Visual(link.get("name", ""), size, placement))  # type: ignore[arg-type]
    return tuple(visuals)


@lru_cache(maxsize=8)
def _model(params: BipedParams) -> tuple[pin.Model, pin.Data]:
    model = floating_model(params)
    return model, model.createData()


def link_placements(q: np.ndarray, params: BipedParams) -> dict[str, np.ndarray]:
    """World placement (N, 4, 4) of every visual link for floating configurations q (N, 9)."""
    model, data = _model(params)
    links = sorted({v.link for v in robot_visuals(params)})
    ids = {link: model.getFrameId(link, pin.FrameType.BODY) for link in links}
    out = {link: np.empty((len(q), 4, 4)) for link in links}
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        for link, fid in ids.items():
            out[link][k] = data.oMf[fid].homogeneous
    return out


def foot_transforms(foot_pose: np.ndarray) -> np.ndarray:
    r"""World transforms (N, 4, 4) that move the stance-rooted robot onto its sole pose.

    The stance model has its sole frame at the origin (on y =
    hip_half_width, which a pitch about y leaves alone). With the sole
    frame at (x, z) pitched by :math:`\theta`, a point p of the flat robot
    goes to :math:`R_y(\theta)\, p + (x, 0, z)`.
    """
    pose = np.asarray(foot_pose, dtype=float)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    out = np.tile(np.eye(4), (len(pose), 1, 1))
    out[:, 0, 0], out[:, 0, 2], out[:, 2, 0], out[:, 2, 2] = c, s, -s, c
    out[:, 0, 3], out[:, 2, 3] = pose[:, 0], pose[:, 1]
    return out


def _translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _quaternions(rotations: np.ndarray) -> list[list[float]]:
    # three.js wants (x, y, z, w), which is Eigen's coeffs() order.
    return [pin.Quaternion(r).coeffs().tolist() for r in rotations]


def _clip(frames: np.ndarray, fps: float, transforms: np.ndarray) -> AnimationClip:
    """Keyframe tracks (position, quaternion) for node transforms (N, 4, 4)."""
    times = frames.tolist()
    clip = AnimationClip(fps=fps)
    clip.tracks["position"] = AnimationTrack("position", "vector3", list(times),
                                             transforms[:, :3, 3].tolist())
    clip.tracks["quaternion"] = AnimationTrack("quaternion", "quaternion", list(times),
                                               _quaternions(transforms[:, :3, :3]))
    return clip


def _positions(points: np.ndarray) -> np.ndarray:
    """Pure translations (N, 4, 4) from points (N, 3)."""
    out = np.tile(np.eye(4), (len(points), 1, 1))
    out[:, :3, 3] = points
    return out


def _material(color: int, opacity: float = 1.0, wireframe: bool = False) -> g.MeshPhongMaterial:
    # Translucent boxes show their front faces only (three.js FrontSide = 0):
    # with meshcat's default DoubleSide every box would be two layers deep.
    return g.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0,
                               side=0 if opacity < 1.0 else 2, wireframe=wireframe, wireframeLinewidth=2.0)


def _loop(points: np.ndarray, color: int) -> g.LineLoop:
    return g.LineLoop(g.PointsGeometry(np.asarray(points, dtype=np.float32).T),
                      g.LineBasicMaterial(color=color))


class _Geometry:
    """Per-run placements computed once, shared by layout and drawing."""

    def __init__(self, run: ReplayRun):
        p = run.params
        self.run = run
        n = len(run.t)
        self.stance_x = np.zeros(n) if run.stance_x is None else np.asarray(run.stance_x, dtype=float)
        shift = _positions(np.column_stack([self.stance_x, np.zeros(n), np.zeros(n)]))
        self.true = link_placements(run.q_true, p)
        if run.foot_pose is not None:  # the true robot only: the estimate believes a flat foot
            moved = foot_transforms(run.foot_pose)  # the sole pose in the world (x includes the stance x)
            self.true = {link: moved @ m for link, m in self.true.items()}
        else:
            self.true = {link: shift @ m for link, m in self.true.items()}
        # the estimate: flat on the current stance foot
        self.est = {link: shift @ m for link, m in link_placements(run.q_est, p).items()}
        # the support polygon in the world: [lo, hi] x (a preview walk), or None
        self.support = None if run.support is None else np.asarray(run.support, float) + self.stance_x[:, None]
        trunk_com_local = np.array([0.0, 0.0, p.trunk_com_fraction * p.trunk_length, 1.0])
        self.trunk_com = (self.true["trunk"] @ trunk_com_local)[:, :3]
        self.y_front = p.trunk_width / 2 + 0.015  # beside the trunk, on the camera's side

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        pts = [m[:, :3, 3] for m in (*self.true.values(), *self.est.values())]
        p = self.run.params
        top = np.concatenate([(m @ np.array([0, 0, p.trunk_length, 1.0]))[:, :3]
                              for m in (self.true["trunk"], self.est["trunk"])])
        feet = [[self.run.heel_x + x, 0, 0] for x in (self.stance_x.min(), self.stance_x.max())]
        feet += [[self.run.toe_x + x, 0, 0] for x in (self.stance_x.min(), self.stance_x.max())]
        allp = np.concatenate(pts + [top, feet])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        lo[2] = 0.0
        w = max(p.trunk_width, 2 * p.hip_half_width + p.foot_width) / 2
        lo[1], hi[1] = -w, w
        return lo, hi


def scene_layout(geoms: Sequence[_Geometry], offset: float) -> SceneLayout:
    """Look-at point and camera placement that frame every run."""
    offsets = tuple(i * offset for i in range(len(geoms)))
    los, his = zip(*(gm.extent() for gm in geoms))
    lo = np.min([l + [0, dy, 0] for l, dy in zip(los, offsets)], axis=0)
    hi = np.max([h + [0, dy, 0] for h, dy in zip(his, offsets)], axis=0)
    center = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.5 * hi[2]])
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    # Distance at which a sphere of that radius fills the vertical field of
    # view, plus 40 % of margin (the legend and the GUI take screen corners).
    distance = 1.4 * radius / math.sin(math.radians(CAMERA_FOV_DEG / 2))
    direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    return SceneLayout(center=center, camera=distance * direction, offsets=offsets)


def _draw_robot(vis: meshcat.Visualizer, base: str, palette: Palette, params: BipedParams,
                placements: dict[str, np.ndarray], anim: Animation, frames: np.ndarray,
                fps: float, inflate: float = 0.0) -> None:
    for i, visual in enumerate(robot_visuals(params)):
        node = vis[f"{base}/{visual.link}"]
        child = node[f"visual{i}"]
        size = [float(s) + inflate for s in visual.size]
        child.set_object(g.Box(size), _material(palette.color(visual.link), palette.opacity,
                                                palette.wireframe))
        child.set_transform(visual.origin)
    for link, transforms in placements.items():
        node = vis[f"{base}/{link}"]
        node.set_transform(transforms[0])
        anim.clips[node.path] = _clip(frames, fps, transforms)


def _pin_marker(vis: meshcat.Visualizer, path: str, color: int, height: float, radius: float) -> None:
    """A ball at ``height`` on a thin stem down to the node's origin (a ground point)."""
    vis[f"{path}/ball"].set_object(g.Sphere(radius), _material(color))
    vis[f"{path}/ball"].set_transform(_translation(0, 0, height))
    vis[f"{path}/stem"].set_object(g.Box([STEM, STEM, height]), _material(color))
    vis[f"{path}/stem"].set_transform(_translation(0, 0, height / 2))


def _animate_points(vis: meshcat.Visualizer, path: str, points: np.ndarray, anim: Animation,
                    frames: np.ndarray, fps: float) -> None:
    transforms = _positions(points)
    node = vis[path]
    node.set_transform(transforms[0])
    anim.clips[node.path] = _clip(frames, fps, transforms)


def _draw_run(vis: meshcat.Visualizer, gm: _Geometry, y_offset: float, anim: Animation,
              speed: float) -> None:
    run, p = gm.run, gm.run.params
    base = f"{ROOT}/{run.label}"
    vis[base].set_transform(_translation(0, y_offset, 0))
    frames, fps = run.frames, frame_rate(speed, run)
    _draw_robot(vis, f"{base}/true", TRUE_PALETTE, p, gm.true, anim, frames, fps)
    _draw_robot(vis, f"{base}/estimate", ESTIMATE_PALETTE, p, gm.est, anim, frames, fps,
                inflate=ESTIMATE_INFLATION)

    # Stance sole (left foot, y = +hip_half_width): on the ground, and on the
    # foot's top face, where the ZMP pins cross it and stay visible.
    w, half = p.hip_half_width, p.foot_width / 2
    corners = np.array([[run.heel_x, w - half], [run.toe_x, w - half],
                        [run.toe_x, w + half], [run.heel_x, w + half]])
    n = len(run.t)
    at_stance = np.column_stack([gm.stance_x, np.zeros(n), np.zeros(n)])
    for name, z in (("sole", 0.0008), ("sole_top", p.ankle_height + 0.0008)):
        vis[f"{base}/{name}"].set_object(_loop(np.column_stack([corners, np.full(4, z)]), SOLE_COLOR))
        if np.any(gm.stance_x):  # a walk: the outline follows the current stance foot
            _animate_points(vis, f"{base}/{name}", at_stance, anim, frames, fps)

    if run.support is not None:
        # A preview walk: both soles outlined (the swing foot's moves with it: on the
        # floor in double support) and the support polygon, a translucent band on
        # the ground under both feet from lo to hi (the stance sole in single
        # support, the hull of both soles in double support), animated by its x
        # position and x scale.
        sw = vis[f"{base}/swing_sole"]
        sw.set_object(_loop(np.column_stack([corners[:, 0], corners[:, 1] - w, np.full(4, 0.0008 - p.ankle_height)]),
                            SOLE_COLOR))
        sw.set_transform(gm.true["r_foot"][0])
        anim.clips[sw.path] = _clip(frames, fps, gm.true["r_foot"])
        width = 2 * (w + half)
        vis[f"{base}/support/band"].set_object(g.Box([1.0, width, SUPPORT_THICKNESS]),
                                               _material(SUPPORT_COLOR, SUPPORT_OPACITY))
        lo, hi = gm.support[:, 0], gm.support[:, 1]
        node = vis[f"{base}/support"]
        transforms = _positions(np.column_stack([(lo + hi) / 2, np.zeros(n), np.full(n, SUPPORT_THICKNESS / 2)]))
        node.set_transform(transforms[0])
        clip = _clip(frames, fps, transforms)
        clip.tracks["scale"] = AnimationTrack("scale", "vector3", frames.tolist(),
                                              [[float(max(d, 1e-4)), 1.0, 1.0] for d in hi - lo])
        anim.clips[node.path] = clip

    # ZMP pins: the ZMP is a ground point; the balls stand above the stance
    # foot (which would hide them), true below believed so both stay visible.
    # They are drawn on the stance sole's centre line (y = hip_half_width),
    # not at the record's y ZMP: the model is sagittal, so its y ZMP is the
    # lateral balance of a robot with no lateral dynamics (about 0, between
    # the feet) and says nothing about the sole; x is what is checked.
    h_true = p.ankle_height + ZMP_RADIUS + 0.002
    h_believed = h_true + 2.2 * ZMP_RADIUS
    for name, color, height, zmp in (("zmp_true", ZMP_TRUE_COLOR, h_true, run.zmp_true),
                                     ("zmp_believed", ZMP_BELIEVED_COLOR, h_believed, run.zmp_believed)):
        _pin_marker(vis, f"{base}/{name}", color, height, ZMP_RADIUS)
        n = len(zmp)
        _animate_points(vis, f"{base}/{name}",
                        np.column_stack([zmp[:, 0] + gm.stance_x, np.full(n, w), np.zeros(n)]), anim, frames, fps)

    # Trunk centroid of the true robot, and the FLC's target for it (same
    # height, same y in front of the trunk: the gap reads as the x error).
    vis[f"{base}/trunk_com/ball"].set_object(g.Sphere(TRUNK_MARKER_RADIUS * 0.8), _material(TRUNK_COM_COLOR))
    com = gm.trunk_com.copy()
    com[:, 1] = gm.y_front
    _animate_points(vis, f"{base}/trunk_com", com, anim, frames, fps)
    if run.trunk_target is not None:
        ref = com.copy()
        ref[:, 0] = run.trunk_target + gm.stance_x
        vis[f"{base}/trunk_reference/ball"].set_object(g.Sphere(TRUNK_MARKER_RADIUS),
                                                       _material(TRUNK_REFERENCE_COLOR))
        vis[f"{base}/trunk_reference/bar"].set_object(g.Box([STEM, STEM, 0.06]),
                                                      _material(TRUNK_REFERENCE_COLOR))
        _animate_points(vis, f"{base}/trunk_reference", ref, anim, frames, fps)


def _draw_ground(vis: meshcat.Visualizer, layout: SceneLayout) -> None:
    # Large enough to fill the view to the horizon from the default camera;
    # the grid (5 cm) gives the step its scale.
    c = layout.center
    half = 4.0 * max(0.5, float(np.linalg.norm(layout.camera)))
    vis[f"{ROOT}/ground"].set_object(g.Box([2 * half, 2 * half, 0.004]), _material(GROUND_COLOR))
    vis[f"{ROOT}/ground"].set_transform(_translation(c[0], c[1], -0.002))
    half = min(half, 1.5)
    x0, x1 = c[0] - half, c[0] + half
    y0, y1 = c[1] - half, c[1] + half
    step = 0.05
    xs = np.arange(math.ceil(x0 / step), math.floor(x1 / step) + 1) * step
    ys = np.arange(math.ceil(y0 / step), math.floor(y1 / step) + 1) * step
    segs = [[[x, y0, 0.0004], [x, y1, 0.0004]] for x in xs] + [[[x0, y, 0.0004], [x1, y, 0.0004]] for y in ys]
    pts = np.asarray(segs, dtype=np.float32).reshape(-1, 3).T
    vis[f"{ROOT}/grid"].set_object(g.LineSegments(g.PointsGeometry(pts), g.LineBasicMaterial(color=GRID_COLOR)))


#: Playback frame rates (frames, i.e. samples, per second) a replay accepts:
#: slower than a frame every MIN_FPS**-1 s or faster than MAX_FPS is no
#: replay anyone can watch, and ``speed / dt`` overflows to inf for huge speeds.
MIN_FPS = 1e-3
MAX_FPS = 1e5


def frame_rate(speed: float, run: ReplayRun) -> float:
    """The animation's frames per second, ``speed / run.dt``, checked to be
    finite and in [MIN_FPS, MAX_FPS]; :class:`ReplayError` names the speed
    range that would be accepted for this run."""
    fps = speed / run.dt
    if not (math.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise ReplayError(
            f"speed {speed:g} plays run {run.label!r} (dt = {run.dt:g} s) at {fps:g} frames per "
            f"second; give a speed from {MIN_FPS * run.dt:g} to {MAX_FPS * run.dt:g} "
            f"({MIN_FPS:g} to {MAX_FPS:g} frames per second)")
    return fps


def build_scene(vis: meshcat.Visualizer, runs: Sequence[ReplayRun], *, speed: float = 1.0,
                play: bool = True, offset: float = 0.4) -> SceneLayout:
    """Draw ``runs`` into ``vis`` (replacing an earlier replay) and set the animation.

    ``speed`` scales playback (1: the run's real time; 0.25: four times
    slower): each run's animation runs at ``speed / dt`` frames per second,
    one frame per sample. ``offset`` is the y distance between runs (m).
    """
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise ReplayError(f"speed must be a positive number, got {speed!r}")
    if not (isinstance(offset, (int, float)) and math.isfinite(offset)):
        raise ReplayError(f"offset must be a finite number (m), got {offset!r}")
    if not runs:
        raise ReplayError("nothing to replay: no run given")
    for run in runs:  # before drawing anything
        frame_rate(float(speed), run)
    geoms = [_Geometry(run) for run in runs]
    layout = scene_layout(geoms, offset)

    vis[ROOT].delete()
    vis["/Background"].set_property("top_color", BACKGROUND_TOP)
    vis["/Background"].set_property("bottom_color", BACKGROUND_BOTTOM)
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    c = layout.center
    vis[ROOT].set_transform(_translation(-c[0], -c[1], -c[2]))
    _draw_ground(vis, layout)

    anim = Animation()
    for gm, dy in zip(geoms, layout.offsets):
        _draw_run(vis, gm, dy, anim, float(speed))
    # The camera sits in the "rotated" frame (x, z, -y of the world).
    x, y, z = layout.camera
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated"].set_object(g.PerspectiveCamera(fov=CAMERA_FOV_DEG, near=0.01, far=100))
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])
    vis.set_animation(anim, play=play, repetitions=1)
    return layout
