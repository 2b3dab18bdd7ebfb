"""``t2biped figures``: the command line of :func:`t2biped.figures.make_figures`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import FAILED_RUNS_NOTE, IMAGES, make_figures

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.


def _cmd_figures(args: Any) -> int:
    only = None
    if args.only:
        only = [n.strip() for n in args.only.split(",") if n.strip()]
    estimators = None
    if args.estimators:
        estimators = [e.strip().lower() for e in args.estimators.split(",") if e.strip()]
    seeds, frame_step = args.seeds, args.frame_step
    if args.fast:
        seeds = min(seeds, 2)
        frame_step = max(frame_step, 8)
        estimators = estimators or ["ekf", "ukf", "srukf"]
    report = make_figures(args.out, seeds=seeds, frame_step=frame_step, estimators=estimators, only=only,
                          progress=False if args.no_progress else None)
    print(f"figures: {len(report.written)} images written, {len(report.skipped)} skipped"
          + (f" ({', '.join(report.skipped)})" if report.skipped else "")
          + f"; {report.runs} runs ({report.runs_failed} failed) in {report.wall_s:.1f} s")
    if report.failed:
        print(f"failed runs ({FAILED_RUNS_NOTE}):")
        for line in report.failed:
            print(f"  - {line}")
    return 0


def add_figures_parser(subparsers: Any) -> None:
    """Register ``t2biped figures`` on the main parser's subparsers."""
    from ..argtypes import int_at_least, path_arg

    p = subparsers.add_parser(
        "figures", help="regenerate every image of the README and the docs site (docs/img)",
        description="Makes its own runs with fixed seeds and writes " + ", ".join(IMAGES)
                    + ". replay.png needs Chromium (skipped with a message without it).")
    p.add_argument("--out", type=path_arg, default=Path("docs/img"), metavar="DIR",
                   help="folder the images are written to (created; default docs/img)")
    p.add_argument("--seeds", type=int_at_least(1), default=10, metavar="N",
                   help="runs per estimator of Figures 3 and 4 (default 10)")
    p.add_argument("--frame-step", type=int_at_least(1), default=1, metavar="K",
                   help="one GIF frame every K samples (default 1: all 41)")
    p.add_argument("--estimators", default=None, metavar="LIST",
                   help="estimators of Figure 4 (default: ekf,ukf,srukf,pf,pf-optimal)")
    p.add_argument("--only", default=None, metavar="LIST",
                   help="comma-separated image names to make (default: all)")
    p.add_argument("--fast", action="store_true",
                   help="a quick check: 2 seeds, EKF/UKF/SRUKF only, a GIF frame every 8 samples")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_figures)
