"""The ``t2biped`` command line.

A user's mistake (bad option, missing file, invalid value) prints one line
on stderr and exits with status 2; it never shows a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .errors import T2BipedError

EXIT_USAGE = 2


class UsageError(T2BipedError, ValueError):
    """A command-line value is wrong; reported with exit status 2."""


def _cmd_urdf(args: argparse.Namespace) -> int:
    from .urdf import write_all

    for path in write_all(args.out):
        print(f"wrote {path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    """Model summary and a ZMP trace along a smooth sway of the stance leg."""
    from .model import landmarks, stance_model, summary
    from .zmp import margin, zmp

    model = stance_model()
    data = model.createData()
    print(summary(model))
    if args.samples < 2:
        raise UsageError(f"--samples must be >= 2, got {args.samples}")
    q0 = np.array([0.05, -0.3, 0.25, -0.3, 0.6, -0.3])
    amplitude = np.array([0.1, 0.0, 0.0, 0.3, 0.2, 0.0])
    omega = 2.0 * np.pi / args.period
    marks = landmarks(model, data, q0)
    heel, toe = marks["heel"][0], marks["toe"][0]
    print(f"stance sole: heel x = {heel:+.3f} m, toe x = {toe:+.3f} m")
    print("    t (s)   x_zmp (m)   y_zmp (m)   margin (m)")
    for t in np.linspace(0.0, args.period, args.samples):
        s, c = np.sin(omega * t), np.cos(omega * t)
        q, v, a = q0 + amplitude * s, amplitude * omega * c, -amplitude * omega**2 * s
        p = zmp(model, data, q, v, a)
        print(f"  {t:7.3f}  {p[0]:+10.4f}  {p[1]:+10.4f}  {float(margin(p[0], heel, toe)):+10.4f}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "fuzzy":
        from .fuzzy import bench
    else:
        from .estimation import bench  # type: ignore[no-redef]
    result = bench.run_benchmark()
    print(bench.format_report(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="t2biped", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("urdf", help="write biped7.urdf and biped7_stance.urdf")
    p.add_argument("--out", type=Path, default=Path("urdf"), help="output folder (default: urdf)")
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("info", help="model summary and a ZMP trace of a swaying pose")
    p.add_argument("--samples", type=int, default=11, help="samples in the trace (default 11)")
    p.add_argument("--period", type=float, default=1.0, help="sway period in s (default 1)")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("bench", help="benchmarks against peer libraries")
    p.add_argument("what", choices=["fuzzy", "estimators"])
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (T2BipedError, ValueError, FileNotFoundError, ImportError) as exc:
        print(f"t2biped {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
