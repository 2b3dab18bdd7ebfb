"""``t2biped tune``: tune a T1FLC or T2FLC and write a preset with its provenance."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..argtypes import int_at_least, path_arg
from ..choices import ESTIMATORS, NOISE_READINGS, PLANTS

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

__all__ = ["add_tune_parser"]


def _cmd_tune(args: argparse.Namespace) -> int:
    from ..experiments.cli import backend_from_args
    from ..sim import SimConfig, parse_noise
    from .run import HOLDOUT_FIRST_SEED, tune

    if args.out.suffix != ".toml":
        raise ValueError(f"--out must name a .toml preset file, got {str(args.out)!r}")
    variance = parse_noise(args.noise)
    config = SimConfig(controller=f"{args.type}flc", estimator=args.estimator, preset=args.template,
                       process_noise=variance, measurement_noise=variance,
                       process_noise_on=args.process_noise_on, filter_process_noise=args.filter_q)
    train = range(args.first_seed, args.first_seed + args.seeds)
    holdout = range(HOLDOUT_FIRST_SEED + args.first_seed, HOLDOUT_FIRST_SEED + args.first_seed + args.holdout)
    result = tune(args.out, kind=args.type, sim_config=config, train_seeds=train, holdout_seeds=holdout,
                  budget=args.budget, popsize=args.popsize, seed=args.seed, template=args.template,
                  widths=args.widths, input_centres=args.input_centres, model_error=args.model_error,
                  backend=backend_from_args(args), resume=not args.fresh,
                  progress=False if args.no_progress else None)
    print(f"wrote {result.path} ({result.nfev} evaluations, score {result.score:.6f})")
    print(f"training seeds {train.start}-{train.stop - 1}: tip rate {result.train[0]:.2f}, "
          f"MZSM {result.train[1]:+.4f} m")
    for name in ("tuned", "template"):
        h = result.holdout[name]
        label = "tuned" if name == "tuned" else f"template ({args.template})"
        print(f"held-out seeds {holdout.start}-{holdout.stop - 1}, {label:<22}: tipped {h['tip_rate']:.2f} "
              f"[{h['tip_ci'][0]:.2f}, {h['tip_ci'][1]:.2f}], MZSM {h['mzsm']:+.4f} "
              f"[{h['mzsm_ci'][0]:+.4f}, {h['mzsm_ci'][1]:+.4f}] m")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from ..experiments.cli import backend_from_args

    from ..loop.registry import gait_kind

    gait = gait_kind(args.gait)
    default = ",".join(gait.compare_readings)
    readings = [r.strip() for r in (args.readings or default).split(",") if r.strip()]
    bad = [r for r in readings if r not in NOISE_READINGS]
    if not readings or bad or len(set(readings)) != len(readings):
        raise ValueError(f"--readings: give distinct values of {', '.join(NOISE_READINGS)}")
    try:
        errors = [float(e) for e in args.model_errors.split(",") if e.strip()]
    except ValueError:
        raise ValueError(f"--model-errors: numbers in [0, 1), got {args.model_errors!r}") from None
    if not errors or any(not 0 <= e < 1 for e in errors):
        raise ValueError(f"--model-errors: numbers in [0, 1), got {args.model_errors!r}")
    progress = False if args.no_progress else None
    if gait.walk_loop:  # the walk's study tunes on walks of --steps steps on --plants
        from ..experiments.typecompare_walk import run_walk_type_comparison

        result = run_walk_type_comparison(args.out, plants=args.plants, readings=readings, model_errors=errors,
                                          steps=args.steps, budget=args.budget, popsize=args.popsize,
                                          train_seeds=args.seeds, holdout=args.holdout, seed=args.seed,
                                          estimator=args.estimator, template=args.template,
                                          backend=backend_from_args(args), progress=progress)
    else:
        from ..experiments.typecompare import run_type_comparison

        result = run_type_comparison(args.out, readings=readings, model_errors=errors, budget=args.budget,
                                     popsize=args.popsize, train_seeds=args.seeds, holdout=args.holdout,
                                     seed=args.seed, estimator=args.estimator, backend=backend_from_args(args),
                                     progress=progress)
    for path in result.files:
        print(f"wrote {path}")
    return 0


def add_tune_parser(subparsers: Any) -> None:
    """Register ``t2biped tune``."""
    from ..experiments.cli import _list_of, _variance, add_backend_arguments, model_error_arg

    p = subparsers.add_parser(
        "tune", help="tune a fuzzy trunk controller (differential evolution) and write a preset",
        description="Minimizes the tip rate, then maximizes the mean MZSM, of the closed loop on the "
                    "training seeds; writes PRESET.toml with its provenance and reports on held-out "
                    "seeds. Stop with Ctrl-C and run the same command again to resume from "
                    "PRESET.toml.ckpt.json (--fresh starts over).")
    p.add_argument("--type", choices=["t1", "t2"], default="t2", help="T1FLC or T2FLC (default t2)")
    p.add_argument("--budget", type=int_at_least(2), default=240, metavar="N",
                   help="closed-loop objective evaluations (default 240)")
    p.add_argument("--seeds", type=int_at_least(1), default=4, metavar="N",
                   help="training seeds S .. S+N-1 (default 4)")
    p.add_argument("--first-seed", type=int_at_least(0), default=0, metavar="S", help="first training seed")
    p.add_argument("--holdout", type=int_at_least(1), default=50, metavar="N",
                   help="held-out seeds, from 1000 + S (default 50)")
    p.add_argument("--out", type=path_arg, required=True, metavar="PRESET.toml", help="the tuned preset file")
    p.add_argument("--seed", type=int_at_least(0), default=0, help="the optimizer's seed (default 0)")
    p.add_argument("--popsize", type=int_at_least(1), default=2,
                   help="population = popsize x parameters (default 2)")
    p.add_argument("--template", choices=["calibrated", "paper"], default="calibrated",
                   help="preset the search starts from and whose structure it keeps (default calibrated)")
    p.add_argument("--widths", choices=["shared", "per_set"], default="shared",
                   help="T2 footprint widths: one scale per variable (default) or one per set")
    p.add_argument("--input-centres", action="store_true", help="also tune the input sets' centres")
    p.add_argument("--estimator", choices=ESTIMATORS, default="srukf", help="state estimator of the loop")
    p.add_argument("--noise", default="paper", help="'none', 'paper' or a variance (default paper)")
    p.add_argument("--process-noise-on", choices=NOISE_READINGS, default="model",
                   help="where the process noise w enters: state, model (only the filters' Q) or torque")
    p.add_argument("--filter-q", type=_variance, default=None, metavar="VAR",
                   help="the filters' Q as a variance on every component (default: the noise's own)")
    p.add_argument("--model-error", type=model_error_arg, default=0.0, metavar="E",
                   help="plant model error, relative half-width (default 0)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint and start over")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_arguments(p, "evaluations")
    p.set_defaults(func=_cmd_tune)

    p = subparsers.add_parser(
        "compare-types", help="T1FLC against T2FLC tuned at equal cost, per noise reading and model error",
        description="Tunes a T1FLC and a T2FLC per cell with the same budget, seeds and objective, and "
                    "reports every controller (tuned, paper, calibrated; T1 and T2) on held-out seeds. "
                    "Writes presets/, typecompare.csv, typecompare.md and typecompare.png. Interrupted, "
                    "the same command resumes from the presets' checkpoints.")
    p.add_argument("--out", type=path_arg, default=Path("out/typecompare"), metavar="DIR", help="output folder")
    p.add_argument("--gait", choices=["paper", "preview"], default="paper",
                   help="paper (the paper's step; default) or preview (the preview walk: objective steps walked, "
                        "then falls, then MZSM; writes typecompare_walk.csv and typecompare_walk.md)")
    p.add_argument("--readings", default=None, metavar="LIST",
                   help="comma-separated noise readings (state, model, torque; default model,state,torque, "
                        "with --gait preview model,torque)")
    p.add_argument("--plants", type=_list_of(PLANTS, "plants"), default=["rigid", "mujoco"],
                   metavar="LIST", help="--gait preview: plants, comma-separated (default rigid,mujoco)")
    p.add_argument("--steps", type=int_at_least(1), default=10, metavar="N",
                   help="--gait preview: steps of every walk (default 10)")
    p.add_argument("--template", default=None, metavar="PRESET",
                   help="--gait preview: the preset tuned from and compared with (default walk; calibrated "
                        "while walk is not a preset)")
    p.add_argument("--model-errors", default="0,0.1,0.2", metavar="LIST",
                   help="comma-separated plant model errors, relative half-widths")
    p.add_argument("--budget", type=int_at_least(2), default=240, metavar="N",
                   help="closed-loop objective evaluations per tuned controller")
    p.add_argument("--popsize", type=int_at_least(1), default=2, help="population = popsize x parameters")
    p.add_argument("--seeds", type=int_at_least(1), default=4, metavar="N", help="training seeds 0 .. N-1")
    p.add_argument("--holdout", type=int_at_least(1), default=50, metavar="N", help="held-out seeds 1000 ..")
    p.add_argument("--seed", type=int_at_least(0), default=0, help="the optimizer's seed")
    p.add_argument("--estimator", choices=ESTIMATORS, default="srukf", help="state estimator of the loop")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_arguments(p, "evaluations")
    p.set_defaults(func=_cmd_compare)
