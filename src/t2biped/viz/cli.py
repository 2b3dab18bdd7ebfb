"""``t2biped replay``: the command line of the Meshcat replay.

The main CLI registers it with :func:`add_replay_parser`; ``python -m
t2biped.viz`` runs it alone (:func:`main`). :func:`replay_main` lets
:class:`~t2biped.viz.record.ReplayError` and ``t2biped.records.run_files.RunFileError``
(both ``ValueError``) propagate, for the caller to print as one line.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from ..argtypes import path_arg
from .errors import ReplayError

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

EXIT_USAGE = 2

DESCRIPTION = ("Replay a saved run in Meshcat: the true robot (opaque blue) and the estimated "
               "one (orange wireframe), the stance sole, the true (green) and believed (red) "
               "ZMP, the trunk centroid (black) and its fuzzy-controller reference (magenta).")


def configure_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the replay's arguments to ``parser`` and make it run :func:`replay_main`."""
    parser.add_argument("run_file", nargs="?", type=path_arg, metavar="RUN_FILE",
                        help="run file written by `t2biped run` (.npz)")
    parser.add_argument("--compare", nargs=2, type=path_arg, metavar=("A", "B"),
                        help="show two runs side by side, offset in y (instead of RUN_FILE)")
    parser.add_argument("--html", type=path_arg, metavar="OUT.html",
                        help="write a standalone page with the whole animation (opens offline, "
                             "no server) instead of serving")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="playback speed: 1 = the run's real time (default), 0.25 = 4x slower")
    parser.add_argument("--offset", type=float, default=None, metavar="DY",
                        help="y distance between compared runs in m (default 0.4)")
    parser.add_argument("--port", type=int, default=None,
                        help="web port of the Meshcat server (default: first free from 7000); "
                             "an error if in use")
    parser.add_argument("--open", action="store_true", dest="open_browser",
                        help="open the page in the default web browser")
    parser.add_argument("--paused", action="store_true",
                        help="do not start playing when the page opens")
    parser.add_argument("--serve-for", type=float, default=None, metavar="SECONDS",
                        help="stop the server after SECONDS (default: run until Ctrl-C)")
    parser.set_defaults(func=replay_main)
    return parser


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``replay`` on the main CLI's ``add_subparsers()`` object; return its parser."""
    parser = subparsers.add_parser("replay", help="Meshcat replay of saved runs (browser or HTML)",
                                   description=DESCRIPTION)
    return configure_parser(parser)


def _runs(args: argparse.Namespace) -> list[Path]:
    if args.compare and args.run_file is not None:
        raise ReplayError("give either RUN_FILE or --compare A B, not both")
    if args.compare:
        return list(args.compare)
    if args.run_file is None:
        raise ReplayError("no run to replay: give RUN_FILE, or --compare A B")
    if args.offset is not None:
        raise ReplayError("--offset applies to --compare only")
    return [args.run_file]


def replay_main(args: argparse.Namespace) -> int:
    """Run ``t2biped replay`` with parsed ``args``; return the exit status.

    Serving blocks until Ctrl-C (or ``--serve-for`` seconds), then stops
    the server; ``--html`` writes the page and returns at once.
    """
    from ..records.safe_files import check_output_path
    from .api import DEFAULT_OFFSET, export_html, replay

    paths = _runs(args)
    records: Any = paths if len(paths) > 1 else paths[0]
    offset = DEFAULT_OFFSET if args.offset is None else args.offset
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ReplayError(f"--speed must be a positive number, got {args.speed!r}")
    play = not args.paused

    if args.html is not None:
        if args.port is not None or args.serve_for is not None:
            raise ReplayError("--port and --serve-for apply to the server, not to --html")
        check_output_path(args.html, "--html", ReplayError)  # before loading the runs
        out = export_html(records, args.html, speed=args.speed, play=play, offset=offset)
        print(f"wrote {out} (standalone page: open it in a browser, no server needed)")
        if args.open_browser:
            import webbrowser

            webbrowser.open(out.resolve().as_uri(), new=2)
        return 0

    if args.serve_for is not None and not (math.isfinite(args.serve_for) and args.serve_for >= 0):
        raise ReplayError(f"--serve-for must be a number of seconds >= 0, got {args.serve_for!r}")
    try:
        vis = replay(records, speed=args.speed, play=play, offset=offset, port=args.port,
                     open_browser=args.open_browser)
    except KeyboardInterrupt:  # Ctrl-C while starting: replay() has stopped its server
        print("t2biped replay: interrupted while starting the server", file=sys.stderr)
        return 130
    window = vis.window
    try:
        names = " vs ".join(str(p) for p in paths)
        print(f"t2biped replay: {names}")
        print(f"Meshcat is serving the replay at {vis.url()}", flush=True)
        print("  blue: true robot, orange: estimate; pins: green true ZMP, red believed ZMP; "
              "magenta: trunk-centroid reference")
        print("  Open Controls > Animations: play / pause / time."
              + ("" if args.serve_for is not None else " Ctrl-C stops the server."), flush=True)
        deadline = None if args.serve_for is None else time.monotonic() + args.serve_for
        while deadline is None or time.monotonic() < deadline:
            if not window.alive:
                raise ReplayError("the Meshcat server stopped unexpectedly")
            time.sleep(0.1)
    except KeyboardInterrupt:
        print("\nstopping the Meshcat server", flush=True)
    finally:
        window.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    return configure_parser(argparse.ArgumentParser(prog="t2biped replay", description=DESCRIPTION))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m t2biped.viz ...``: one line on stderr and status 2 for a user's mistake;
    Ctrl-C stops a running server with status 0 (the way to stop it) and
    anything else (loading, writing --html) with one line and status 130."""
    args = build_parser().parse_args(argv)
    try:
        return replay_main(args)
    except KeyboardInterrupt:
        print("t2biped replay: interrupted", file=sys.stderr)
        return 130
    except (ValueError, ImportError) as exc:
        print(f"t2biped replay: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a path the user gave cannot be read or written
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"t2biped replay: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_USAGE
