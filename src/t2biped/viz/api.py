"""The replay's Python API (re-exported by :mod:`t2biped.viz`)."""

from __future__ import annotations

import os
import webbrowser
from pathlib import Path
from typing import Any, Sequence

import meshcat

from ..records.safe_files import atomic_write, check_output_path
from . import _quiet  # noqa: F401  (first: silences meshcat's import warning)
from .errors import ReplayError
from .legend import legend_html
from .offline import OfflineWindow
from .record import RecordLike, prepare_runs
from .scene import build_scene
from .server import start_visualizer

__all__ = ["replay", "compare", "export_html", "render_html", "offline_visualizer", "close",
           "DEFAULT_OFFSET"]

#: Default y distance between compared runs (m): clear of the 0.1 m trunk.
DEFAULT_OFFSET = 0.4


def offline_visualizer(title: str = "t2biped replay", legend: str = "") -> meshcat.Visualizer:
    """A ``meshcat.Visualizer`` with no server; its ``static_html()`` is a standalone page."""
    return meshcat.Visualizer(window=OfflineWindow(title=title, legend_html=legend))


def replay(records: RecordLike | Sequence[RecordLike], *, vis: meshcat.Visualizer | None = None,
           speed: float = 1.0, play: bool = True, offset: float = DEFAULT_OFFSET,
           labels: Sequence[str] | None = None, port: int | None = None,
           host: str = "127.0.0.1", open_browser: bool = False) -> meshcat.Visualizer:
    """Show one run (or several, side by side in y) in Meshcat; return the visualizer.

    Parameters
    ----------
    records:
        A :class:`t2biped.records.run_files.RunRecord` (or any object with its ``arrays``,
        ``config`` and ``meta``), a run file path, or a sequence of them
        (compared side by side, ``offset`` m apart in y).
    vis:
        Draw into this visualizer instead of starting a server, e.g.
        :func:`offline_visualizer` (no server) or one you already have.
    speed:
        Playback speed: 1 is the run's real time, 0.25 four times slower.
    play:
        Start playing as soon as a browser shows the scene.
    labels:
        Names of the runs in Meshcat's scene tree (default: file stems).
    port, host:
        Where a new server listens (default: the first free port from 7000
        on 127.0.0.1); a port in use raises :class:`PortInUseError`.
    open_browser:
        Open the page in the default web browser.

    A new server stops with ``vis.close()``, or at interpreter exit.
    Raises :class:`ReplayError` (bad record or option, server trouble) or
    :class:`t2biped.records.run_files.RunFileError` (missing, corrupt, wrong-version file).
    """
    runs = prepare_runs(records, labels)  # check everything before starting a server
    own = vis is None
    if vis is None:
        vis = start_visualizer(port=port, host=host)
    try:
        build_scene(vis, runs, speed=speed, play=play, offset=offset)
    except BaseException:
        if own:
            vis.close()
        raise
    if open_browser:

        url = vis.url()
        if url:
            webbrowser.open(url, new=2)
    return vis


def compare(first: RecordLike, second: RecordLike, *more: RecordLike, **kwargs: Any) -> meshcat.Visualizer:
    """:func:`replay` of two or more runs side by side (same keywords)."""
    return replay([first, second, *more], **kwargs)


def render_html(records: RecordLike | Sequence[RecordLike], *, speed: float = 1.0, play: bool = True,
                offset: float = DEFAULT_OFFSET, labels: Sequence[str] | None = None) -> str:
    """The standalone page of a replay, as text (no server involved)."""
    runs = prepare_runs(records, labels)
    title = "t2biped replay: " + " vs ".join(run.label for run in runs)
    vis = offline_visualizer(title=title)
    layout = build_scene(vis, runs, speed=speed, play=play, offset=offset)
    vis.window.legend_html = legend_html(runs, speed, layout.offsets)
    return vis.static_html()


def export_html(records: RecordLike | Sequence[RecordLike], path: str | os.PathLike, *,
                speed: float = 1.0, play: bool = True, offset: float = DEFAULT_OFFSET,
                labels: Sequence[str] | None = None) -> Path:
    """Write the standalone page of a replay to ``path``; return the path.

    The page embeds meshcat's viewer (three.js included) and the whole
    animation, so it opens from disk with no server and no network. The
    file is written to a temporary name and renamed, so an interrupted
    export never leaves half a page (nor a temporary file); a directory, a
    missing folder or a non-regular target (``/dev/null``, a FIFO) is
    refused with :class:`ReplayError` before anything is rendered.
    """
    target = check_output_path(path, "HTML page", ReplayError)  # before rendering
    page = render_html(records, speed=speed, play=play, offset=offset, labels=labels)
    return atomic_write(target, page, what="HTML page", error=ReplayError)


def close(vis: meshcat.Visualizer) -> None:
    """Stop the server behind ``vis`` (no-op for an offline visualizer)."""
    window = getattr(vis, "window", None)
    if window is not None and hasattr(window, "close"):
        window.close()


