"""The ``t2biped`` command line.

A user's mistake (bad option, missing file, invalid value) prints one line
on stderr and exits with status 2; it never shows a traceback. Ctrl-C
(SIGINT) or SIGTERM prints one line and exits with status 130, whatever the
command was doing (importing, simulating, writing: files are written
atomically, so none is left half-written).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Sequence

from .argtypes import float_in_range, int_at_least, int_in_range, path_arg, preset_arg
from .choices import CONTROLLERS, ESTIMATORS, GAITS
from .cliparser import Parser
from .errors import SimulationError, T2BipedError

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

EXIT_USAGE = 2
DESCRIPTION = """\
The biped of Wang et al. (2013), type-2 fuzzy trunk control on SRUKF state
estimates, rebuilt on Pinocchio: simulate it, reproduce the paper's Table 3
and Figure 4, replay runs in the browser. Start with `t2biped run`; each
command has its own --help. Terms (ZMP, margin, MZSM, tip): docs/glossary.md."""
#: Optional packages by top-level module, with the extra that installs each
#: (pyproject.toml): a command that needs one names the install line.
OPTIONAL_MODULES = {"meshcat": "viz", "dask": "dask", "distributed": "dask",
                    "filterpy": "bench", "pyit2fls": "bench"}
#: Bounds of ``info --samples`` (one printed line each) and ``--period`` (s):
#: a shorter period overflows omega**2, a longer one is no sway.
MAX_SAMPLES = 100_000
PERIOD_RANGE = (1e-3, 1e6)


class UsageError(T2BipedError, ValueError):
    """A command-line value is wrong; reported with exit status 2."""


def _cmd_urdf(args: argparse.Namespace) -> int:
    from .records.safe_files import check_output_dir
    from .robot.urdf import write_all

    check_output_dir(args.out, "--out")
    for path in write_all(args.out):
        print(f"wrote {path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    """Model summary and a ZMP trace along a smooth sway of the stance leg."""
    import numpy as np

    from .robot.model import landmarks, stance_model, summary
    from .robot.zmp import margin, zmp

    # argparse bounds both (MAX_SAMPLES, PERIOD_RANGE); checked again for
    # callers that build the Namespace themselves.
    if not 2 <= args.samples <= MAX_SAMPLES:
        raise UsageError(f"--samples must be an integer from 2 to {MAX_SAMPLES}, got {args.samples}")
    if not (np.isfinite(args.period) and PERIOD_RANGE[0] <= args.period <= PERIOD_RANGE[1]):
        raise UsageError(f"--period must be a time from {PERIOD_RANGE[0]:g} to {PERIOD_RANGE[1]:g} s, "
                         f"got {args.period}")
    model = stance_model()
    data = model.createData()
    print(summary(model))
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


def _cmd_run(args: argparse.Namespace) -> int:
    """One step of the Figure 2 loop, saved as a run record."""
    from .gaits.paper_step import GaitParams
    from .loop.registry import gait_kind, resolve
    from .records.run_files import check_run_path, save_run
    from .sim import SimConfig, parse_noise, simulate, summarize

    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    check_run_path(args.out)  # before the simulation, not after
    variance = parse_noise(args.noise)
    gait = gait_kind(args.gait)
    preset = args.preset if args.preset is not None else gait.preset
    args.plant = gait.plant if args.plant is None else args.plant
    args.steps = gait.steps if args.steps is None else args.steps
    config = SimConfig(controller=args.controller, estimator=args.estimator, preset=preset,
                       process_noise=variance, measurement_noise=variance,
                       process_noise_on=args.process_noise_on, plant=args.plant,
                       filter_process_noise=None if args.filter_q == "auto" else args.filter_q,
                       model_error=args.model_error, gait=GaitParams(steps=args.steps), gait_name=args.gait)
    config, choice = _auto_filter_q(args, config)
    record = simulate(config, args.seed)
    if choice is not None:
        from .walk.loop import _json_safe

        record.meta["walk"]["filter_q_auto"] = _json_safe(choice)
    path = save_run(record, args.out)
    s = summarize(record)
    for line in resolve(gait.report)(record, config, s, args.seed, str(args.out)):
        print(line)
    print(f"saved {path}")
    # A tip is reported (and counted as a fall by the experiments); the exit
    # status says whether the run itself could go on to the end of the step.
    return 1 if s["physical_fall"] else 0


def _gait_dependent_defaults(p: argparse.ArgumentParser) -> None:
    """``run --plant`` and ``--steps`` default to the gait's (``GaitKind.plant``, ``steps``: the main job's
    walk, and the paper's one-step reproduction with ``--gait paper``), resolved in :func:`_cmd_run`."""
    from .loop.registry import GAIT_KINDS

    for action in p._actions:
        if action.dest in ("plant", "steps"):
            action.default = None
            action.help = (action.help.split(" (default")[0].replace(" the paper's; default)", " the paper's)")
                           + " (default: " + ", ".join(f"{getattr(kind, action.dest)} with --gait {name}"
                                                        for name, kind in GAIT_KINDS.items()) + ")")


def _allow_auto_filter_q(p: argparse.ArgumentParser) -> None:
    """``t2biped run --filter-q``: a variance as before (on the preview walk Q = VAR I_14), or ``auto``
    (the preview walk: sigma_a per channel chosen by the NEES on training seeds, :mod:`t2biped.walk.consistency`)."""
    action = next(a for a in p._actions if a.dest == "filter_q")
    variance = action.type

    def variance_or_auto(text: str):
        return "auto" if text == "auto" else variance(text)

    action.type = variance_or_auto
    action.help = ("variance the estimators assume for w (their Q). --gait paper: default the paper's, Q = the w "
                   "of --noise (under --process-noise-on torque, the induced covariance). --gait preview: default "
                   "the walk filter's unmodelled acceleration (WalkSensing, sigma_a = 8 rad/s^2); a VAR gives Q = "
                   "VAR I on the 14 channels; 'auto' picks sigma_a per channel whose NEES is consistent on training "
                   "seeds (about 3 minutes)")


def _auto_filter_q(args: argparse.Namespace, config):
    """``--filter-q auto``: (the config with the chosen sigma_a, the choice's record), or (config, None)."""
    if args.filter_q != "auto":
        return config, None
    from dataclasses import replace

    from .loop.registry import estimator_kind, gait_kind
    from .walk.consistency import auto_walk_sensing, format_choice

    if not (gait_kind(config.gait_name).walk_loop and estimator_kind(config.estimator).filters):
        raise UsageError("--filter-q auto chooses the preview walk's filter noise: give --gait preview and "
                         "an --estimator other than none")
    sensing, choice = auto_walk_sensing(config.preview.replace(steps=int(config.gait.steps)), config.plant,
                                        config.estimator, config.measurement_noise, config.walk_sensing,
                                        params=config.biped)
    print(format_choice(choice))
    return replace(config, walk_sensing=sensing), choice


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from .loop.registry import gait_kind, resolve
    from .records.safe_files import check_output_path

    gait = gait_kind(args.gait)
    name = gait.preset
    if args.shipped and args.out is not None:
        raise UsageError("--shipped rewrites the package's own preset: give --shipped or --out, not both")
    out = None if args.shipped else (args.out if args.out is not None else Path(f"{name}.toml"))
    if out is not None:
        check_output_path(out, "--out")  # before the calibration, not after
    path = resolve(gait.calibrate)(out)
    print(f"wrote {path}")
    if out is not None:
        print(f"use it with: t2biped run --gait {gait.name} --preset {out}")
    return 0


#: ``t2biped bench WHAT``: the module whose ``run_benchmark()`` and ``format_report()`` it runs.
BENCHMARKS = {
    "fuzzy": "t2biped.fuzzy.bench",                 # T2FLC against pyit2fls
    "estimators": "t2biped.estimation.bench",       # SRUKF against filterpy
    "runner": "t2biped.experiments.bench",          # the lockstep grid against one simulate per run
    "plants": "t2biped.plants.bench",               # MuJoCo against the rigid plant
    "integrators": "t2biped.dynamics.integration",           # accuracy bars of the integrators
    "floor": "t2biped.loop.floor",                  # the loop against its ABA floor
    "release": "t2biped.benchmarks.release",        # today's Table 3 grid against the previous release
}


def _cmd_bench(args: argparse.Namespace) -> int:
    import importlib

    bench = importlib.import_module(BENCHMARKS[args.what])
    result = bench.run_benchmark()
    print(bench.format_report(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .experiments.cli import add_physics_arguments

    parser = Parser(prog="t2biped", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("urdf", help="write biped7.urdf, biped7_stance.urdf and biped7_mujoco.xml")
    p.add_argument("--out", type=path_arg, default=Path("urdf"), help="output folder (default: urdf)")
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("info", help="model summary and a ZMP trace of a swaying pose")
    p.add_argument("--samples", type=int_in_range(2, MAX_SAMPLES), default=11,
                   help=f"samples in the trace, 2 to {MAX_SAMPLES} (default 11)")
    p.add_argument("--period", type=float_in_range(*PERIOD_RANGE, unit=" s"), default=1.0,
                   help=f"sway period in s, {PERIOD_RANGE[0]:g} to {PERIOD_RANGE[1]:g} (default 1)")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("run", help="the main job: a walk of the Figure 2 loop (T2FLC on SRUKF predictions, MuJoCo, "
                                   "the preview gait, 10 steps), or with --gait paper the paper's one step; "
                                   "saves the record")
    p.add_argument("--controller", choices=CONTROLLERS, default="t2flc",
                   help="trunk controller: t2flc (the paper's type-2 fuzzy), t1flc (its type-1 counterpart), "
                        "pid (the baseline) or ctc (computed torque, no trunk control)")
    p.add_argument("--estimator", choices=ESTIMATORS, default="srukf",
                   help="state estimator the controllers act on: srukf (the paper's), ukf, ekf, pf, pf-optimal, "
                        "or none (the raw measurement)")
    p.add_argument("--preset", type=preset_arg, default=None,
                   help="fuzzy preset (t1flc/t2flc only): paper, calibrated (default with --gait paper: the one "
                        "that keeps this robot's foot flat noise-free), walk (default with --gait preview: "
                        "calibrated on the walk) or a tuned PRESET.toml")
    p.add_argument("--noise", default="paper",
                   help="'none', 'paper' (w, v ~ N(0, 1e-3 I)) or a variance (default: paper)")
    add_physics_arguments(p)
    _allow_auto_filter_q(p)
    p.add_argument("--gait", choices=GAITS, default="preview",
                   help="preview (the main job: ZMP preview control with double support, controller ctc, t1flc "
                        "or t2flc; default) or paper (the paper's one-step reproduction, repeated with --steps)")
    _gait_dependent_defaults(p)
    p.add_argument("--seed", type=int_at_least(0), default=0,
                   help="seed of the run's noise draws; one run per call (table3 runs many seeds)")
    p.add_argument("--out", type=path_arg, default=Path("run.npz"), help="record file (default run.npz)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("calibrate", help="recompute the calibrated (or, --gait preview, the walk) fuzzy preset "
                                         "from our model")
    p.add_argument("--gait", choices=GAITS, default="paper",
                   help="paper: the 'calibrated' preset, on the paper's step; preview: the 'walk' preset, on the "
                        "preview walk (t2biped.tuning.calibrate_walk)")
    p.add_argument("--out", type=path_arg, default=None,
                   help="output preset file (default: calibrated.toml, or walk.toml with --gait preview, in the "
                        "current folder)")
    p.add_argument("--shipped", action="store_true",
                   help="rewrite the preset shipped inside the package instead (for maintainers)")
    p.set_defaults(func=_cmd_calibrate)

    from .experiments.cli import add_parsers as add_experiment_parsers
    from .viz import add_replay_parser  # light: meshcat loads only when used

    add_replay_parser(sub)
    add_experiment_parsers(sub)

    p = sub.add_parser("bench", help="benchmarks against peer libraries")
    p.add_argument("what", choices=list(BENCHMARKS),
                   help="fuzzy (against pyit2fls), estimators (against filterpy), runner (lockstep grid), "
                        "plants (MuJoCo against rigid), integrators, floor (loop CPU time over its ABA floor) or "
                        "release (today's table3 grid against the previous release, CPU time; a git checkout)")
    p.set_defaults(func=_cmd_bench)

    from .figures.cli import add_figures_parser  # light: numpy only until it runs
    from .tuning.cli import add_tune_parser

    add_figures_parser(sub)
    add_tune_parser(sub)
    return parser


EXIT_INTERRUPTED = 130


def _sigterm_as_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt("SIGTERM")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``t2biped ARGS``; return the exit status (0, 1 failed, 2 usage, 130 interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # SIGTERM (a batch system, `kill`) stops like Ctrl-C: one line, status 130.
    previous = None
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None)):
        previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    args: argparse.Namespace | None = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        args.argv = argv
        return _dispatch(args)
    except KeyboardInterrupt as exc:
        signame = str(exc) if str(exc) in ("SIGINT", "SIGTERM") else "SIGINT"
        message = getattr(args, "interrupt_message", None)
        command = f" {args.command}" if args is not None else ""
        print(message(signame) if message else f"t2biped{command}: interrupted by {signame}",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _dispatch(args: argparse.Namespace) -> int:
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except SimulationError as exc:  # not the user's mistake: the simulated robot fell
        print(f"t2biped {args.command}: simulation failed: {exc}", file=sys.stderr)
        return 1
    except (T2BipedError, ValueError, ImportError) as exc:
        root = (getattr(exc, "name", None) or "").split(".")[0] if isinstance(exc, ModuleNotFoundError) else ""
        if root in OPTIONAL_MODULES:
            extra = OPTIONAL_MODULES[root]
            print(f"t2biped {args.command}: needs the optional package {root}: pip install 't2biped[{extra}]' "
                  f"(in a checkout: pip install -e '.[{extra}]')", file=sys.stderr)
            return EXIT_USAGE
        print(f"t2biped {args.command}: error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_status", EXIT_USAGE)  # 75: a store fault worth retrying
    except OSError as exc:  # a path the user gave cannot be read or written
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"t2biped {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
