"""Subcommands ``t2biped table3``, ``t2biped filters`` and ``t2biped sweep``.

The main parser calls :func:`add_parsers` with its subparsers object; each
subcommand sets ``func`` to a handler that takes the parsed Namespace and
returns the exit status. A user's mistake raises ``ValueError`` with a
message naming the option; the main program prints it and exits with 2.

Exit status of a handler: 0 when the files are written (runs that failed,
e.g. a PID robot that fell, are data: counted in the tables and listed on
stderr), 1 when every run of the grid failed (nothing to tabulate: most
likely a broken installation, the first errors are printed), 130 when
SIGINT (Ctrl-C) or SIGTERM stopped the grid, 75 (EX_TEMPFAIL) when a
retryable store fault stopped it or the disk had no room for the tables
(the runs are in the store: resume later), 2 for a store the user must fix
(read-only, not ours, tampered).

Results store and interrupts (:mod:`.store`): every finished run is kept in
``--store`` (default ``OUT/results.sqlite``) as soon as its chunk is done.
``--resume`` takes the runs already there (same configuration, seed and
t2biped code) instead of running them, and gives the same tables as an
uninterrupted run. Without ``--resume`` every run is run again and its row
in the store replaced (the results are the same; other rows are kept);
``--fresh`` deletes the store first; ``--no-store`` keeps none. On SIGINT
or SIGTERM the workers stop, the finished runs stay in the store, the
tables are written from them with a ``PARTIAL: k of n runs`` line at the
top of the Markdown, one line on stderr gives the command that resumes,
and the exit status is 130.

When the store cannot take a chunk (disk full, locked by another process
for more than ``--store-timeout`` s, read-only, an I/O error), the chunk is
retried once after a short wait, then the grid stops the same way: PARTIAL
tables from the runs committed so far, one line on stderr naming the cause
and the command that resumes, exit status 75 (EX_TEMPFAIL: retry later)
or 2 (read-only: the user's to fix).
"""

from __future__ import annotations

import argparse
import errno
import math
import shlex
import sys
from pathlib import Path
from typing import Any

from ..argtypes import path_arg
from ..errors import T2BipedError
from ..choices import CONTROLLERS, ESTIMATORS, MAX_STEPS, NOISE_READINGS, PLANTS, PRESETS, is_preset_file
from ..loop.registry import estimator_kind, gait_kind

from .output import ensure_dir, output_set
from .cli_args import (_common, _int_at_least, _list_of, _positive_int, _preset_arg, _sim_extra,  # noqa: F401
                       _steps, _variance, add_backend_arguments, add_physics_arguments, backend_from_args,
                       model_error_arg, store_from_args)

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

__all__ = ["add_parsers", "backend_from_args", "store_from_args", "resume_command", "cmd_table3",
           "cmd_filters", "cmd_sweep"]


_particles = _int_at_least(2, " (a particle filter needs at least 2 particles)")


def resume_command(args: argparse.Namespace) -> str:
    """The command line that resumes this invocation (its arguments, without
    --fresh, with --resume)."""
    argv = getattr(args, "argv", None)
    if argv is None:
        return f"the same t2biped {args.command} command with --resume"
    argv = [a for a in argv if a != "--fresh"]
    if "--resume" not in argv:
        argv.append("--resume")
    main = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    prog = [sys.executable, "-m", "t2biped"] if main == "__main__.py" else ["t2biped"]
    return shlex.join(prog + argv)


def interrupted_line(args: argparse.Namespace, grid: Any = None, signame: str | None = None) -> str:
    """The one line printed when a signal stopped an experiment."""
    signame = signame or (grid.interrupted if grid is not None else None) or "SIGINT"
    what = f"t2biped {args.command}: interrupted by {signame}"
    if grid is not None:
        what += f" after {len(grid.results)} of {grid.n_specs} runs"
    if getattr(args, "no_store", False):
        return what + "; --no-store: the finished runs were not kept, run the command again"
    store = args.store if args.store is not None else Path(args.out) / "results.sqlite"
    tables = "; tables marked PARTIAL" if grid is not None and grid.partial else ""
    return f"{what}, kept in {store}{tables}. To resume: {resume_command(args)}"


def store_fault_line(args: argparse.Namespace, grid: Any) -> str:
    """The one line printed when a store fault stopped an experiment."""
    tables = "; tables marked PARTIAL" if grid.partial else ""
    return (f"t2biped {args.command}: stopped after {len(grid.results)} of {grid.n_specs} runs: "
            f"{grid.store_fault_message} (the chunk was retried once); the committed runs are kept"
            f"{tables}. To resume: {resume_command(args)}")


#: errno values of a full disk, a full quota, a file-size limit.
_NO_SPACE = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}


class OutputSpaceError(T2BipedError):
    """The tables could not be written for lack of space; the runs are in
    the store, so it is worth retrying (exit status 75, EX_TEMPFAIL)."""

    exit_status = 75


def _run_experiment(args: argparse.Namespace, run: Any) -> Any:
    """``run()`` inside an output set (the files of the experiment are
    replaced together or not at all). ``args.interrupt_message`` tells the
    main program what to print if a KeyboardInterrupt escapes (a second
    Ctrl-C while the tables are written): the resume command."""
    args.interrupt_message = lambda signame: interrupted_line(args, signame=signame)
    try:
        with output_set():
            return run()
    except OSError as exc:
        if exc.errno not in _NO_SPACE:
            raise
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        if getattr(args, "no_store", False):
            kept = "--no-store: the finished runs were not kept; free some space and run it again"
        else:
            store = args.store if args.store is not None else Path(args.out) / "results.sqlite"
            kept = (f"the finished runs are kept in {store}; free some space. To resume: "
                    f"{resume_command(args)}")
        raise OutputSpaceError(f"cannot write{where} ({exc.strerror or exc}); no table was changed; "
                               f"{kept}") from None


def _check_folders(args: argparse.Namespace) -> None:
    """Refuse --out and --save-runs paths that exist and are not folders,
    naming the option, before any run."""
    from ..records.safe_files import check_output_dir

    check_output_dir(args.out, "--out")
    if args.save_runs is not None:
        check_output_dir(args.save_runs, "--save-runs")


def _progress(args: argparse.Namespace) -> bool | None:
    return False if args.no_progress else None


def _finish(result: Any, what: str, args: argparse.Namespace | None = None) -> int:
    grid = result.grid
    for path in result.files:
        print(f"wrote {path}")
    stored = f", {grid.n_from_store} taken from {grid.store}" if grid.n_from_store else ""
    retried = (f", {grid.retries} resubmission(s) after worker processes died" if grid.retries else "")
    print(f"{what}: {len(grid.results)} runs on {grid.backend} in {grid.wall_s:.1f} s "
          f"({grid.n_ok} ok, {len(grid.failures)} failed{stored}{retried})")
    if grid.failures:
        print(grid.failure_report(limit=5), file=sys.stderr)
    unsaved = [r for r in grid.results if r.save_error]
    if unsaved:
        print(f"t2biped {what}: {len(unsaved)} run record(s) could not be saved (their numbers are in the "
              f"tables); first: {unsaved[0].save_error}", file=sys.stderr)
    if grid.interrupted is not None:
        if args is not None:
            print(interrupted_line(args, grid), file=sys.stderr)
        return 130
    if grid.store_fault is not None:
        if args is not None:
            print(store_fault_line(args, grid), file=sys.stderr)
        return grid.store_fault_status or 75
    if grid.n_ok == 0:
        print(f"t2biped {what}: every run failed; the tables hold no statistics", file=sys.stderr)
        return 1
    return 0


def preset_list(text: str) -> list[str]:
    """The fuzzy presets of ``--presets TEXT`` (table3, walk): at least one,
    each a built-in name or an existing PRESET.toml, none twice (its runs
    would count twice). ValueError naming the option otherwise."""
    presets = [p.strip() for p in text.split(",") if p.strip()]
    if not presets:
        raise ValueError(f"--presets: give at least one of {', '.join(PRESETS)} or a PRESET.toml, got {text!r}")
    for p in presets:
        if p not in PRESETS and not is_preset_file(p):
            raise ValueError(f"--presets: unknown fuzzy preset {p!r}; choose from {', '.join(PRESETS)} "
                             "or give an existing PRESET.toml")
    if len(set(presets)) != len(presets):
        raise ValueError(f"--presets: a preset is listed twice ({text}); its runs would count twice")
    return presets


def cmd_table3(args: argparse.Namespace) -> int:
    from .configs import parse_noise_list
    from .table3 import run_table3

    presets = preset_list(args.presets)
    _check_folders(args)
    noises = parse_noise_list(args.noise)
    backend = backend_from_args(args)
    stored = store_from_args(args)
    # output_set: table3.csv, table3.md and table3_runs.csv are replaced
    # together or not at all.
    result = _run_experiment(args, lambda: run_table3(
        args.seeds, first_seed=args.first_seed, presets=presets, noises=noises, backend=backend,
        out_dir=args.out, save_runs=args.save_runs, progress=_progress(args), readings=args.readings,
        plant=args.plant, filter_q=args.filter_q, sim_extra=_sim_extra(args), partial=True, **stored))
    return _finish(result, "table3", args)


def cmd_filters(args: argparse.Namespace) -> int:
    from .filters import run_filters

    estimators = [e.strip().lower() for e in args.estimators.split(",") if e.strip()]
    if len(set(estimators)) != len(estimators):
        raise ValueError(f"--estimators: an estimator is listed twice ({args.estimators})")
    _check_folders(args)
    backend = backend_from_args(args)
    stored = store_from_args(args)
    result = _run_experiment(args, lambda: run_filters(
        args.seeds, first_seed=args.first_seed, estimators=estimators, controller=args.controller,
        preset=args.preset, noise=args.noise, n_particles=args.particles, driver=args.driver,
        backend=backend, out_dir=args.out, save_runs=args.save_runs, progress=_progress(args),
        sim_extra=_sim_extra(args), partial=True, **stored))
    return _finish(result, "filters", args)


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    _check_folders(args)
    backend = backend_from_args(args)
    stored = store_from_args(args)
    result = _run_experiment(args, lambda: run_sweep(
        args.configs, min_var=args.min, max_var=args.max, points=args.points, n_seeds=args.seeds,
        first_seed=args.first_seed, vary=args.vary, fixed=args.fixed, backend=backend,
        out_dir=args.out, save_runs=args.save_runs, progress=_progress(args),
        sim_extra=_sim_extra(args), partial=True, **stored))
    code = _finish(result, "sweep", args)
    for label, bp in result.breaks.items():
        neg = "not in range" if bp["mzsm_negative"] is None else f"{bp['mzsm_negative']:.3g}"
        fall = "no fall" if bp["first_fall"] is None else f"first fall at {bp['first_fall']:.3g}"
        print(f"  {label:<22} mean MZSM < 0 from {neg}; {fall}")
    return code


def _floats(low: float, high: float, what: str):
    """argparse type: a comma-separated list of numbers in [low, high]."""

    def parse(text: str) -> list[float]:
        try:
            items = [float(t) for t in text.split(",") if t.strip()]
        except ValueError:
            items = []
        if not items or not all(math.isfinite(v) and low <= v <= high for v in items):
            raise argparse.ArgumentTypeError(f"give comma-separated {what} in [{low:g}, {high:g}], got {text!r}")
        return items

    return parse


def cmd_walk_sweep(args: argparse.Namespace) -> int:
    """The preview walk over a gait grid (issue 21, item 6)."""
    from .gait_sweep import gait_sweep, write_gait_sweep

    ensure_dir(args.out, "--out")

    def progress(row: dict) -> None:
        if not args.no_progress:
            walked = f"{row['steps_walked']}/{row['steps']}" if row["reachable"] else "out of reach"
            print(f"  {row['plant']:<6} step {row['step_length']:.2f} m, {row['step_time']:g} s/step, double "
                  f"support {100 * row['double_support_fraction']:.0f}%, CoM {row['com_height']:g} m: {walked}",
                  flush=True)

    rows = gait_sweep(args.step_lengths, args.double_support, args.step_times, args.com_heights, args.plants,
                      args.steps, progress)
    for path in write_gait_sweep(rows, args.out):
        print(f"wrote {path}")
    return 0


def _walk_presets(args: argparse.Namespace) -> list[str]:
    """``--presets`` of ``t2biped walk``: by default the gait's (``GaitKind.grid_presets``)."""
    return preset_list(args.presets or gait_kind(args.gait).grid_presets)


def cmd_walk(args: argparse.Namespace) -> int:
    from .walk import run_walk
    from .walk_preview_grid import skipped_by_reason

    presets = _walk_presets(args)
    _check_folders(args)
    noise = 1e-3 if args.noise is None else args.noise
    readings = args.readings or list(gait_kind(args.gait).grid_readings)
    extra = {} if args.filter_q is None else {"filter_process_noise": args.filter_q}
    if args.model_error:
        extra["model_error"] = args.model_error
    backend = backend_from_args(args)
    stored = store_from_args(args)
    result = _run_experiment(args, lambda: run_walk(
        args.seeds, steps=args.steps, first_seed=args.first_seed, noise=noise, presets=presets,
        readings=readings, plants=args.plants, backend=backend, out_dir=args.out,
        save_runs=args.save_runs, progress=_progress(args), sim_extra=extra, partial=True, gait=args.gait,
        controllers=args.controllers, estimators=args.estimators, **stored))
    if result.note:
        print(result.note)
    for why, cells in skipped_by_reason(result.rows).items():
        print(f"skipped {len(cells)} cell(s), {why} (the list in walk.md)")
    status = _finish(result, "walk", args)
    if result.rows and result.grid.n_ok:
        from .walk import endings_line

        print(endings_line(result.rows))
    return status


def add_parsers(subparsers: Any) -> None:
    """Register ``table3``, ``filters``, ``sweep``, ``walk-sweep`` and ``walk`` on ``subparsers``."""
    for add in (_add_table3_parser, _add_filters_parser, _add_sweep_parser, _add_walk_sweep_parser,
                _add_walk_parser):
        add(subparsers)


def _add_table3_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "table3", help="Table 3: MZSM of every controller configuration, with and without noise",
        description="Every configuration of the walking loop (PID, computed torque alone, T1FLC "
                    "and T2FLC without and with SRUKF, for each fuzzy preset) at each noise level. "
                    "Writes table3.csv, table3.md and table3_runs.csv.")
    _common(p, seeds=100, out="out")
    p.add_argument("--noise", default="none,paper", metavar="LIST",
                   help="comma-separated noise levels: 'none', 'paper' (1e-3) or variances "
                        "(default: none,paper)")
    p.add_argument("--presets", default="paper,calibrated", metavar="LIST",
                   help="fuzzy presets of the T1FLC/T2FLC rows: paper, calibrated or PRESET.toml files "
                        "(default: paper,calibrated)")
    add_physics_arguments(p, readings=True)
    p.set_defaults(func=cmd_table3)


def _add_filters_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "filters", help="Figures 3 and 4: MSE and execution time of EKF, UKF, SRUKF, PF",
        description="Each estimator in the loop (T2FLC by default) at the paper's noise. Writes "
                    "filters.csv, filters.md, filters_runs.csv, figure3.png and figure4.png.")
    _common(p, seeds=100, out="out")
    p.add_argument("--estimators", default="ekf,ukf,srukf,pf,pf-optimal", metavar="LIST",
                   help="estimators to compare (default: ekf,ukf,srukf,pf,pf-optimal)")
    p.add_argument("--controller", default="t2flc", choices=CONTROLLERS,
                   help="controller the estimator feeds (default t2flc)")
    p.add_argument("--preset", default="paper", type=_preset_arg,
                   help="fuzzy preset: paper (default), calibrated or a tuned PRESET.toml")
    p.add_argument("--noise", type=_variance, default=1e-3, metavar="VAR",
                   help="variance of w and v: 'none', 'paper' or a number (default: paper, 1e-3)")
    p.add_argument("--particles", type=_particles, default=200, metavar="N",
                   help="particles of the PF (default 200, the paper's)")
    p.add_argument("--driver", default=None, choices=[e for e in ESTIMATORS if estimator_kind(e).filters],
                   help="replay mode: drive every run with this estimator and replay each "
                        "estimator under test on its measurements and torques (same data for all)")
    add_physics_arguments(p)
    p.set_defaults(func=cmd_filters)


def _add_sweep_parser(subparsers: Any) -> None:
    from .sweep import DEFAULT_SWEEP_CONFIGS

    p = subparsers.add_parser(
        "sweep", help="MZSM against the noise variance (log range): where each controller breaks",
        description="Writes sweep.csv, sweep.md, sweep_runs.csv and sweep.png.")
    _common(p, seeds=20, out="out")
    p.add_argument("--configs", default=DEFAULT_SWEEP_CONFIGS, metavar="LIST",
                   help="comma-separated CONTROLLER[+ESTIMATOR][@PRESET], e.g. "
                        f"'ctc,t2flc+srukf@calibrated' (default: {DEFAULT_SWEEP_CONFIGS})")
    p.add_argument("--min", type=_variance, default=1e-6, metavar="VAR",
                   help="smallest variance (> 0; default 1e-6)")
    p.add_argument("--max", type=_variance, default=1e-2, metavar="VAR",
                   help="largest variance (default 1e-2)")
    p.add_argument("--points", type=_positive_int, default=9, metavar="N",
                   help="log-spaced variances from --min to --max (default 9)")
    p.add_argument("--vary", default="both", choices=["both", "process", "measurement"],
                   help="which noise the variance applies to (default both: w and v)")
    p.add_argument("--fixed", type=_variance, default=1e-3, metavar="VAR",
                   help="variance of the noise not swept with --vary process/measurement "
                        "(default 1e-3)")
    add_physics_arguments(p)
    p.set_defaults(func=cmd_sweep)


def _add_walk_sweep_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "walk-sweep", help="the preview walk over step length x double support x time per step x CoM height",
        description="Noise-free preview walks (t2biped.gaits.preview) on each plant over a gait grid. Writes "
                    "gait_sweep.csv, gait_sweep.md and gait_sweep.png (heat maps of steps walked, with the "
                    "minimum single-support CoP margin in each cell).")
    p.add_argument("--steps", type=_positive_int, default=10, metavar="N", help="steps per walk (default 10)")
    p.add_argument("--step-lengths", type=_floats(0.005, 0.3, "step lengths (m)"),
                   default=[0.04, 0.06, 0.08, 0.10, 0.12, 0.14], metavar="LIST",
                   help="step lengths in m (default 0.04,0.06,0.08,0.10,0.12,0.14)")
    p.add_argument("--double-support", type=_floats(0.0, 0.9, "fractions of the step time"),
                   default=[0.1, 0.2, 0.25, 0.3, 0.4], metavar="LIST",
                   help="double-support fractions of the time per step, rounded to the 25 ms sample "
                        "(default 0.1,0.2,0.25,0.3,0.4)")
    p.add_argument("--step-times", type=_floats(0.1, 5.0, "times per step (s)"), default=[0.8], metavar="LIST",
                   help="time per step, single plus double support, in s (default 0.8)")
    p.add_argument("--com-heights", type=_floats(0.1, 0.3, "CoM heights (m)"), default=[0.26], metavar="LIST",
                   help="CoM heights in m (default 0.26)")
    p.add_argument("--plants", type=_list_of(PLANTS, "plants"), default=["mujoco", "rigid"],
                   metavar="LIST", help="mujoco, rigid or both (default both)")
    p.add_argument("--out", type=path_arg, default=Path("out/walk_sweep"), metavar="DIR",
                   help="output folder (default out/walk_sweep)")
    p.add_argument("--no-progress", action="store_true", help="no line per walk")
    p.set_defaults(func=cmd_walk_sweep)


def _add_walk_parser(subparsers: Any) -> None:
    """Register ``walk``: the paper's step or the preview gait's grid."""
    p = subparsers.add_parser(
        "walk", help="walking experiment: steps walked before a fall, survival over many steps",
        description="Every Table 3 configuration walks --steps steps of the periodic gait, per noise "
                    "reading and plant; a tip ends a walk on the rigid plant, the fall criterion on "
                    "MuJoCo. With --gait preview, the preview-control walk: --controllers x --estimators x "
                    "--plants x --readings (a configuration the preview gait does not offer is listed with "
                    "the reason). Writes walk.csv, walk.md and survival.png.")
    _common(p, seeds=100, out="out")
    p.add_argument("--steps", type=_steps, default=10, metavar="N",
                   help=f"steps to walk, 1 to {MAX_STEPS} (default 10)")
    p.add_argument("--gait", default="paper", choices=["paper", "preview"],
                   help="paper (every Table 3 configuration on the paper's step) or preview (the ZMP "
                        "preview-control walk with double support) (default: paper)")
    p.add_argument("--noise", type=_variance, default=None, metavar="VAR",
                   help="variance of w and v: 'none', 'paper' or a number (default: paper, 1e-3)")
    p.add_argument("--presets", default=None, metavar="LIST",
                   help="fuzzy presets of the T1FLC/T2FLC rows (default: paper,calibrated; with --gait "
                        "preview: walk, or calibrated while walk is not a preset)")
    p.add_argument("--controllers", type=_list_of(CONTROLLERS, "controllers"), default=["pid", "ctc", "t1flc",
                                                                                        "t2flc"],
                   metavar="LIST", help="--gait preview: controllers, comma-separated (default: pid,ctc,t1flc,t2flc)")
    p.add_argument("--estimators", type=_list_of(ESTIMATORS, "estimators"), default=["none", "srukf"],
                   metavar="LIST", help="--gait preview: estimators, comma-separated (default: none,srukf)")
    p.add_argument("--readings", type=_list_of(NOISE_READINGS, "readings"), default=None,
                   metavar="LIST", help="where w enters, comma-separated (default: model,state; with --gait "
                                        "preview model,torque)")
    p.add_argument("--plants", type=_list_of(PLANTS, "plants"), default=["rigid", "mujoco"], metavar="LIST",
                   help="plants, comma-separated (default: rigid,mujoco)")
    p.add_argument("--filter-q", type=_variance, default=None, metavar="VAR",
                   help="variance the estimators assume for w (default: the paper's, that of --noise)")
    p.add_argument("--model-error", type=model_error_arg, default=0.0, metavar="E",
                   help="plant model error, relative half-width (default 0)")
    p.set_defaults(func=cmd_walk)
