"""The drawings of :mod:`t2biped.figures`: stick figures of the biped, the one-step strip, the step
and walk GIFs (matplotlib's Agg canvas, Pillow), and the replay screenshot (headless Chromium).
Each takes a run record and a path and writes one image; none simulates.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

# Imports inside functions are lazy on purpose: matplotlib, PIL and the models load only when a figure is drawn
# (the command line imports this module).

__all__ = ["stick_points", "draw_stick", "strip_figure", "step_gif", "walk_gif", "replay_screenshot"]

_TRUE = "#1f5fbf"
_EST = "#ff8c1a"
_ZMP = "#2ca02c"
_OFF = "#d62728"
_BELIEVED = "#d62728"


def stick_points(q: np.ndarray, model=None, data=None) -> dict[str, np.ndarray]:
    """Sagittal (x, z) points of the stance-rooted biped at joint angles q (6,).

    Keys: ``leg`` (stance ankle, knee, hip, swing knee, swing ankle; (5, 2)),
    ``trunk`` (hip, trunk top; (2, 2)), ``stance_foot`` and ``swing_foot``
    (heel, ankle, toe; (3, 2)), ``trunk_com`` (2,). Pinocchio's forward
    kinematics of :func:`t2biped.robot.model.stance_model`.
    """
    from ..robot.model import landmarks, stance_model
    from ..robot.params import DEFAULT_PARAMS

    if model is None:
        model = stance_model()
    if data is None:
        data = model.createData()
    q = np.asarray(q, dtype=float)[:6]
    marks = landmarks(model, data, q)  # runs the frames' forward kinematics
    xz = lambda p: np.array([p[0], p[2]])  # noqa: E731 - world (x, y, z) -> sagittal (x, z)
    joint = {name: xz(data.oMi[model.getJointId(name)].translation)
             for name in ("stance_ankle", "stance_knee", "stance_hip", "swing_knee", "swing_ankle")}
    top = data.oMi[model.getJointId("stance_hip")].act(np.array([0.0, 0.0, DEFAULT_PARAMS.trunk_length]))
    return {
        "leg": np.array([joint["stance_ankle"], joint["stance_knee"], joint["stance_hip"],
                         joint["swing_knee"], joint["swing_ankle"]]),
        "trunk": np.array([joint["stance_hip"], xz(top)]),
        "stance_foot": np.array([xz(marks["heel"]), joint["stance_ankle"], xz(marks["toe"])]),
        "swing_foot": np.array([xz(marks["swing_heel"]), joint["swing_ankle"], xz(marks["swing_toe"])]),
        "trunk_com": xz(marks["trunk_com"]),
    }


def draw_stick(ax: Any, points: dict[str, np.ndarray], *, dx: float = 0.0, color: str = _TRUE,
               alpha: float = 1.0, lw: float = 2.0, ls: str = "-", zorder: int = 3) -> None:
    """Draw one stick figure from :func:`stick_points` on ``ax``, shifted by ``dx`` (m)."""
    shift = np.array([dx, 0.0])
    for key, width in (("leg", lw), ("trunk", lw * 1.8), ("stance_foot", lw), ("swing_foot", lw)):
        p = points[key] + shift
        ax.plot(p[:, 0], p[:, 1], ls, color=color, lw=width, alpha=alpha, zorder=zorder,
                solid_capstyle="round")
    c = points["trunk_com"] + shift
    ax.plot([c[0]], [c[1]], "o", color=color, ms=lw * 1.6, alpha=alpha, zorder=zorder)


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save_png(fig: Any, path: Path, dpi: int = 100) -> Path:
    from ..experiments.output import atomic_write_bytes

    buf = io.BytesIO()
    # No "Software" entry: the bytes do not change with matplotlib's version.
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    return atomic_write_bytes(path, buf.getvalue())


def _reading_label(reading: str | None) -> str:
    return "noise-free" if reading is None else f"w, v ~ N(0, 1e-3 I), '{reading}' reading"


def strip_figure(record: Any, path: str | Path, *, title: str, every: int = 4,
                 spacing: float = 0.16) -> Path:
    """One step as a strip: the robot every ``every`` samples shifted by ``spacing`` m,
    above the ZMP's path in time against the sole.

    Top: the true robot (blue) and the estimate (orange, dashed), the sole
    under each snapshot, the true ZMP on the ground (green on the sole, a
    red cross off it). Bottom: true ZMP x (m) against time, the sole's
    extent shaded, the believed ZMP dotted, each sample where the true ZMP
    left the sole (margin < 0, a tipping foot) marked in red.
    """
    from ..robot.model import stance_model
    from ..sim import summarize

    heel, toe = float(record.meta["heel_x"]), float(record.meta["toe_x"])
    t = np.asarray(record["t"])
    x_true, x_est = np.asarray(record["x_true"]), np.asarray(record["x_est"])
    zmp_true, zmp_bel = np.asarray(record["zmp_true"])[:, 0], np.asarray(record["zmp_believed"])[:, 0]
    margin = np.asarray(record["margin"])
    off = margin < 0
    s = summarize(record)
    model = stance_model()
    data = model.createData()
    frames = list(range(0, len(t), every))
    if frames[-1] != len(t) - 1:
        frames.append(len(t) - 1)

    fig = _figure(12, 5.2)
    ax, ax_z = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1.5, 1]})
    for i, k in enumerate(frames):
        dx = i * spacing
        ax.plot([heel + dx, toe + dx], [0, 0], "-", color="0.25", lw=5, solid_capstyle="butt", zorder=2)
        draw_stick(ax, stick_points(x_est[k], model, data), dx=dx, color=_EST, alpha=0.8, lw=1.4,
                   ls="--", zorder=3)
        draw_stick(ax, stick_points(x_true[k], model, data), dx=dx, color=_TRUE, lw=1.8, zorder=4)
        if off[k]:
            ax.plot([zmp_true[k] + dx], [-0.012], "x", color=_OFF, ms=8, mew=2, zorder=5)
        else:
            ax.plot([zmp_true[k] + dx], [-0.012], "^", color=_ZMP, ms=6, zorder=5)
        ax.text(dx + 0.02, -0.045, f"k={k}", ha="center", va="top", fontsize=7,
                color=_OFF if off[k] else "0.2")
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=1)
    ax.set_aspect("equal")
    ax.set_ylim(-0.07, 0.48)
    ax.set_xlim(-0.16, (len(frames) - 1) * spacing + 0.16)
    ax.set_axis_off()
    ax.plot([], [], "-", color=_TRUE, lw=1.8, label="true robot")
    ax.plot([], [], "--", color=_EST, lw=1.4, label="SRUKF estimate")
    ax.plot([], [], "^", color=_ZMP, ms=6, ls="none", label="true ZMP on the sole")
    ax.plot([], [], "x", color=_OFF, ms=8, mew=2, ls="none", label="true ZMP off the sole")
    ax.legend(loc="upper left", fontsize=7, ncol=4, frameon=False)

    ax_z.axhspan(heel, toe, color="0.85", lw=0, label="stance sole")
    ax_z.plot(t, zmp_true, "-", color=_ZMP, lw=1.6, label="true ZMP x")
    ax_z.plot(t, zmp_bel, ":", color=_BELIEVED, lw=1.2, label="believed ZMP x (from the estimate)")
    if off.any():
        ax_z.plot(t[off], zmp_true[off], "o", color=_OFF, ms=4, ls="none",
                  label=f"ZMP left the sole ({int(off.sum())} samples)")
    lo = min(heel, float(np.min(zmp_true))) - 0.01
    hi = max(toe, float(np.max(zmp_true))) + 0.01
    ax_z.set_ylim(lo, hi)
    ax_z.set_xlim(t[0], t[-1])
    ax_z.set_xlabel("t (s)")
    ax_z.set_ylabel("x (m)")
    ax_z.grid(alpha=0.3)
    ax_z.legend(loc="upper left", fontsize=7, ncol=4, frameon=False)
    tip = (f"tipped first at sample {s['first_tip_sample']}" if s["tipped"] else "foot flat throughout")
    fig.suptitle(f"{title}: MZSM {s['mzsm']:+.4f} m, {tip}", fontsize=10)
    fig.tight_layout()
    return _save_png(fig, Path(path))


def _sample_time(t: np.ndarray) -> float:
    """The record's sample time (s), the paper's 0.025 s for a one-sample record."""
    return float(t[1] - t[0]) if len(t) > 1 else 0.025


def _gif_frames(n_samples: int, frame_step: int, size: tuple[float, float], rect: tuple, images: list):
    """(k, fig, ax) for every ``frame_step``-th sample: a figure of ``size`` inches with axes at
    ``rect`` and the floor line drawn; once the caller has drawn the frame, it is rendered and
    appended to ``images`` as an RGB Pillow image."""
    from PIL import Image

    for k in range(0, n_samples, max(1, int(frame_step))):
        fig = _figure(*size)
        ax = fig.add_axes(rect)
        ax.axhline(0.0, color="0.6", lw=0.8)
        yield k, fig, ax
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()))


def step_gif(record: Any, path: str | Path, *, frame_step: int = 1, size: tuple[float, float] = (4.0, 3.2),
             dpi: int = 80, speed: float = 0.5, title: str = "") -> Path:
    """Animated GIF of one step: true and estimated stick figures, the sole, the ZMP.

    One frame every ``frame_step`` samples, shown at ``speed`` times real
    time; ``size`` in inches at ``dpi``. The frames are drawn with
    matplotlib's Agg canvas, quantized to a 64-colour palette and written
    by Pillow, looping forever.
    """
    from PIL import Image

    from ..experiments.output import atomic_write_bytes
    from ..robot.model import stance_model

    heel, toe = float(record.meta["heel_x"]), float(record.meta["toe_x"])
    t = np.asarray(record["t"])
    x_true, x_est = np.asarray(record["x_true"]), np.asarray(record["x_est"])
    zmp_true, zmp_bel = np.asarray(record["zmp_true"])[:, 0], np.asarray(record["zmp_believed"])[:, 0]
    off = np.asarray(record["margin"]) < 0
    model = stance_model()
    data = model.createData()
    images: list = []
    for k, fig, ax in _gif_frames(len(t), frame_step, size, (0.02, 0.02, 0.96, 0.86), images):
        ax.plot([heel, toe], [0, 0], "-", color="0.25", lw=5, solid_capstyle="butt")
        draw_stick(ax, stick_points(x_est[k], model, data), color=_EST, alpha=0.75, lw=1.6, ls="--")
        draw_stick(ax, stick_points(x_true[k], model, data), color=_TRUE, lw=2.2, zorder=4)
        ax.plot([zmp_bel[k]], [-0.015], "v", color=_BELIEVED, ms=6, alpha=0.8)
        ax.plot([zmp_true[k]], [-0.015], "x" if off[k] else "^", color=_OFF if off[k] else _ZMP,
                ms=8 if off[k] else 7, mew=2)
        ax.set_xlim(-0.2, 0.25)
        ax.set_ylim(-0.05, 0.48)
        ax.set_aspect("equal")
        ax.set_axis_off()
        state = "ZMP OFF THE SOLE" if off[k] else "ZMP on the sole"
        fig.text(0.03, 0.95, f"t = {t[k]:.3f} s  (k = {k})", fontsize=8, va="top")
        fig.text(0.97, 0.95, state, fontsize=8, va="top", ha="right", color=_OFF if off[k] else _ZMP)
        if title:
            fig.text(0.03, 0.9, title, fontsize=6.5, va="top", color="0.3")
        fig.text(0.97, 0.86, "true robot (blue), estimate (orange)\nZMP: true ^, believed v",
                 fontsize=6, ha="right", va="top", color="0.3")
    dt = _sample_time(t)
    # One palette for every frame, from all of them (a red cross that shows
    # only late in the step keeps its colour).
    w, h = images[0].size
    mosaic = Image.new("RGB", (w, h * len(images)))
    for i, im in enumerate(images):
        mosaic.paste(im, (0, i * h))
    palette = mosaic.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    buf = io.BytesIO()
    duration = max(20, int(round(1000.0 * dt * max(1, int(frame_step)) / speed)))
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=duration,
                   loop=0, optimize=False, disposal=1)
    return atomic_write_bytes(Path(path), buf.getvalue())


def _gif_bytes(images: list, duration: int, colors: int = 64) -> bytes:
    """Frames (PIL RGB images) to a looping GIF with one palette made from all of them."""
    from PIL import Image

    w, h = images[0].size
    mosaic = Image.new("RGB", (w, h * len(images)))
    for i, im in enumerate(images):
        mosaic.paste(im, (0, i * h))
    palette = mosaic.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=duration,
                   loop=0, optimize=False, disposal=1)
    return buf.getvalue()


def walk_gif(record: Any, path: str | Path, *, frame_step: int = 4, size: tuple[float, float] = (5.0, 2.6),
             dpi: int = 72, speed: float = 1.0, window: float = 0.7, title: str = "") -> Path:
    """Animated GIF of a preview walk (a record of :func:`t2biped.walk.loop.preview_record`).

    Each frame: the stick figure of both legs with both feet (Pinocchio FK of
    the stance model at the true joint angles, placed at the stance ankle's
    world x), the support polygon on the floor (the stance sole, or the hull
    of both soles in double support: the record's ``support``), the total CoP
    of the measured ground forces (green, red when its margin is < 0), and
    the phase. The view follows the robot, ``window`` m wide; one frame every
    ``frame_step`` samples at ``speed`` times real time.
    """

    from ..experiments.output import atomic_write_bytes
    from ..robot.model import stance_model

    t = np.asarray(record["t"])
    x_true = np.asarray(record["x_true"])
    x_st = np.asarray(record["stance_ankle_x"])
    support = np.asarray(record["support"]) + x_st[:, None]
    cop = np.asarray(record["zmp_true"])[:, 0] + x_st
    margin = np.asarray(record["margin"])
    phase = np.asarray(record["phase"]) if "phase" in record.arrays else np.ones(len(t), dtype=int)
    steps = np.asarray(record["step_index"])
    names = ("standing", "single support", "double support")
    n_exchanged = np.concatenate([[0], np.cumsum(np.diff(x_st) != 0)])
    model = stance_model()
    data = model.createData()
    images: list = []
    for k, fig, ax in _gif_frames(len(t), frame_step, size, (0.01, 0.01, 0.98, 0.80), images):
        pts = stick_points(x_true[k], model, data)
        hip = pts["leg"][2, 0] + x_st[k]
        for m in np.arange(np.floor(hip - window), hip + window, 0.1):  # floor ticks every 0.1 m
            ax.plot([m, m], [-0.012, 0.0], color="0.75", lw=0.8)
        ax.fill_between(support[k], [-0.008, -0.008], [0.0, 0.0], color=_ZMP, alpha=0.35, lw=0)
        ax.plot(support[k], [-0.004, -0.004], "-", color=_ZMP, lw=1.2)
        # colour by physical leg: the labels swap at every exchange, the legs do not
        stance_c, swing_c = (_TRUE, _EST) if n_exchanged[k] % 2 == 0 else (_EST, _TRUE)
        shift = np.array([x_st[k], 0.0])
        for key, color in (("stance_foot", stance_c), ("swing_foot", swing_c)):
            ax.plot(*(pts[key] + shift).T, "-", color=color, lw=2.0, solid_capstyle="round", zorder=3)
        ax.plot(*(pts["leg"][:3] + shift).T, "-", color=stance_c, lw=2.0, solid_capstyle="round", zorder=4)
        ax.plot(*(pts["leg"][2:] + shift).T, "-", color=swing_c, lw=2.0, solid_capstyle="round", zorder=3)
        ax.plot(*(pts["trunk"] + shift).T, "-", color="0.25", lw=3.6, solid_capstyle="round", zorder=5)
        ax.plot(*(pts["trunk_com"] + shift), "o", color="0.25", ms=3.2, zorder=5)
        ok = margin[k] >= 0
        ax.plot([cop[k]], [-0.02], "^", color=_ZMP if ok else _OFF, ms=6)
        ax.set_xlim(hip - window / 2, hip + window / 2)
        ax.set_ylim(-0.04, 0.5)
        ax.set_aspect("equal")
        ax.set_axis_off()
        ph = names[int(phase[k])] if 0 <= int(phase[k]) < len(names) else ""
        fig.text(0.02, 0.97, f"t = {t[k]:5.2f} s   step {int(steps[k]) + 1}   {ph}", fontsize=8, va="top")
        fig.text(0.98, 0.97, "the two legs (blue, orange), support polygon (green), CoP ^", fontsize=6,
                 va="top", ha="right", color="0.3")
        if title:
            fig.text(0.02, 0.89, title, fontsize=6.5, va="top", color="0.3")
    dt = _sample_time(t)
    duration = max(20, int(round(1000.0 * dt * max(1, int(frame_step)) / speed)))
    return atomic_write_bytes(Path(path), _gif_bytes(images, duration, colors=32))


# ---------------------------------------------------------------------------
# the Meshcat screenshot
# ---------------------------------------------------------------------------

def replay_screenshot(record: Any, path: str | Path, *, size: tuple[int, int] = (800, 600),
                      budget_ms: int = 1500) -> Path | None:
    """PNG of the Meshcat replay page of ``record`` (offline, headless Chromium).

    Returns None when no Chromium is found (nothing is written then); a
    browser that fails raises :class:`t2biped.viz.ReplayError`.
    """
    import tempfile

    from ..viz.browser import find_chromium, screenshot

    if find_chromium() is None:
        return None
    from ..viz import export_html

    with tempfile.TemporaryDirectory(prefix="t2biped-figures-") as tmp:
        page = export_html(record, Path(tmp) / "replay.html", play=False)
        shot = screenshot(page, Path(tmp) / "replay.png", size=size, budget_ms=budget_ms, offline=True)
        from ..experiments.output import atomic_write_bytes

        return atomic_write_bytes(Path(path), shot.read_bytes())
