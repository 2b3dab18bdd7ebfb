"""The experiment commands' shared options: seeds and output, where the runs execute, the results
store, the physics (noise reading, plant, model error, steps, filter Q), and how they become a
backend, a store and the loop's extra settings. :mod:`t2biped.experiments.cli` and the tuning
CLI build their parsers from these.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..argtypes import int_at_least, int_in_range, path_arg
from ..choices import MAX_STEPS, NOISE_READINGS, PLANTS
from .store import BUSY_TIMEOUT_S

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

__all__ = ["add_backend_arguments", "add_physics_arguments", "backend_from_args", "store_from_args",
           "model_error_arg"]

_int_at_least = int_at_least  # the one integer type, shared with the other CLIs
_positive_int = _int_at_least(1)
_nonneg_int = _int_at_least(0)
#: --steps: 1 .. MAX_STEPS (a walk's memory and time grow with it).
_steps = int_in_range(1, MAX_STEPS, " (steps of a walk)")
#: A particle filter needs two particles at least (one cannot be resampled
#: into a distribution); refused here, before any run.


def _variance(text: str) -> float:
    from ..sim import parse_noise

    try:
        return parse_noise(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _common(p: argparse.ArgumentParser, *, seeds: int, out: str) -> None:
    g = p.add_argument_group("runs and output")
    g.add_argument("--seeds", type=_positive_int, default=seeds, metavar="N",
                   help=f"Monte Carlo runs per cell (default {seeds})")
    g.add_argument("--first-seed", type=_nonneg_int, default=0, metavar="S",
                   help="seeds are S .. S+N-1, the same for every configuration (default 0)")
    g.add_argument("--out", type=path_arg, default=Path(out), metavar="DIR",
                   help=f"folder the files are written to (created; default {out})")
    g.add_argument("--save-runs", type=path_arg, default=None, metavar="DIR",
                   help="also save every run record (.npz) in DIR (on a remote Dask cluster: "
                        "on the workers' file system)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    st = p.add_argument_group("results store (every finished run, kept as soon as its chunk is done)")
    st.add_argument("--resume", action="store_true",
                    help="take the runs already in the store (same configuration, seed and t2biped "
                         "code) instead of running them: completes an interrupted grid, same tables")
    st.add_argument("--fresh", action="store_true",
                    help="delete the store first (default without --resume: run every run again and "
                         "replace its stored row, keeping the others)")
    sx = st.add_mutually_exclusive_group()
    sx.add_argument("--store", type=path_arg, default=None, metavar="FILE",
                    help="SQLite file of the store (default: OUT/results.sqlite)")
    sx.add_argument("--no-store", action="store_true",
                    help="keep no store (an interrupt then loses the finished runs' numbers)")
    st.add_argument("--store-timeout", type=_store_timeout, default=BUSY_TIMEOUT_S, metavar="S",
                    help="seconds a store write waits for another process's lock before the grid "
                         f"stops with a resume line (default {BUSY_TIMEOUT_S:g})")
    b = add_backend_arguments(p, "runs")
    b.add_argument("--retries", type=_nonneg_int, default=2, metavar="N",
                   help="resubmit the unfinished chunks up to N times per grid when local worker "
                        "processes die (killed, out of memory); default 2")


#: Longest --store-timeout (s): a day; beyond that a held lock is a hang.
MAX_STORE_TIMEOUT_S = 86400.0


def _store_timeout(text: str) -> float:
    """argparse type of --store-timeout: seconds, from 0 to a day."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid time {text!r} (seconds)") from None
    if not 0 <= value <= MAX_STORE_TIMEOUT_S:
        raise argparse.ArgumentTypeError(f"must be from 0 to {MAX_STORE_TIMEOUT_S:g} s, got {text}")
    return value


def add_backend_arguments(p: argparse.ArgumentParser, what: str) -> Any:
    """--jobs, --dask-local, --scheduler (read by :func:`backend_from_args`); returns the group."""
    b = p.add_argument_group(f"where the {what} execute (default: a process pool on every core)")
    b.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                   help="local worker processes (default: all cores; 1 = serial, in this process)")
    x = b.add_mutually_exclusive_group()
    x.add_argument("--dask-local", type=_positive_int, default=None, metavar="N",
                   help="start a Dask LocalCluster with N worker processes (127.0.0.1 only)")
    x.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="run on the Dask cluster whose scheduler is at ADDR (tcp://HOST:PORT); "
                        "its workers need t2biped installed")
    return b


def _preset_arg(text: str) -> str:
    from ..argtypes import preset_arg

    return preset_arg(text)


def model_error_arg(text: str) -> float:
    """argparse type of --model-error: a relative half-width in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number {text!r}") from None
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"must lie in [0, 1), got {value}")
    return value


def add_physics_arguments(p: argparse.ArgumentParser, *, readings: bool = False, steps: bool = True) -> None:
    """--process-noise-on (or --readings), --plant, --filter-q, --model-error and
    --steps, shared by run and the experiments."""
    p.add_argument("--model-error", type=model_error_arg, default=0.0, metavar="E",
                   help="plant model error: masses, inertias, CoMs scaled by factors uniform in "
                        "[1-E, 1+E] drawn from each seed; controllers keep the nominal model (default 0)")
    if steps:
        p.add_argument("--steps", type=_steps, default=1, metavar="N",
                       help=f"steps of the periodic gait to walk, 1 to {MAX_STEPS} (default 1, the "
                            "paper's single step)")
    if readings:
        p.add_argument("--readings", type=_list_of(NOISE_READINGS, "readings"), default=list(NOISE_READINGS),
                       metavar="LIST",
                       help="where the process noise w enters, one table each: comma-separated "
                            f"{', '.join(NOISE_READINGS)} (default: all)")
    else:
        p.add_argument("--process-noise-on", choices=NOISE_READINGS, default="model",
                       help="where w enters: 'model' (only the estimators' Q, the paper's text; "
                            "default), 'state' (added to the true state), 'torque' (a random joint torque)")
    p.add_argument("--filter-q", type=_variance, default=None, metavar="VAR",
                   help="variance the estimators assume for w (their Q); default: the paper's, "
                        "Q = the w of --noise (under --process-noise-on torque, the induced covariance)")
    p.add_argument("--plant", choices=PLANTS, default="rigid",
                   help="true dynamics: 'rigid' (welded stance foot, the paper's; default) or "
                        "'mujoco' (contact simulation, the foot can tip)")


def _sim_extra(args: argparse.Namespace) -> dict[str, Any]:
    extra: dict[str, Any] = {"plant": args.plant}
    if getattr(args, "process_noise_on", None) is not None:
        extra["process_noise_on"] = args.process_noise_on
    if args.filter_q is not None:
        extra["filter_process_noise"] = args.filter_q
    if args.model_error:
        extra["model_error"] = args.model_error
    if getattr(args, "steps", 1) != 1:
        extra["gait"] = {"steps": args.steps}
    return extra


def backend_from_args(args: argparse.Namespace):
    from .runner import Backend

    return Backend(jobs=args.jobs, scheduler=args.scheduler, dask_local=args.dask_local,
                   retries=getattr(args, "retries", 2))


def store_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments ``store``, ``resume``, ``fresh`` of run_table3 & co.,
    checked before any run (the messages name the options)."""
    if args.no_store and (args.resume or args.fresh):
        raise ValueError(f"--no-store excludes {'--resume' if args.resume else '--fresh'} "
                         "(there is no store to resume from or to delete)")
    if args.resume and args.fresh:
        raise ValueError("--resume and --fresh exclude each other (resume keeps the stored runs, "
                         "fresh deletes them)")
    if args.no_store:
        return {"store": None, "resume": False, "fresh": False}
    from .store import StoreTarget, check_store_path

    path = args.store if args.store is not None else Path(args.out) / "results.sqlite"
    check_store_path(path, "--store" if args.store is not None else "results store")
    if args.resume and not path.exists():
        print(f"t2biped {args.command}: no results store at {path} yet; running every run",
              file=sys.stderr)
    timeout = getattr(args, "store_timeout", BUSY_TIMEOUT_S)
    return {"store": StoreTarget(path, timeout), "resume": args.resume, "fresh": args.fresh}


def _list_of(allowed: tuple[str, ...], what: str):
    """argparse type: a comma-separated list of distinct values of ``allowed``."""

    def parse(text: str) -> list[str]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        bad = [t for t in items if t not in allowed]
        if not items or bad or len(set(items)) != len(items):
            raise argparse.ArgumentTypeError(f"give distinct {what} from {', '.join(allowed)}, got {text!r}")
        return items

    return parse
