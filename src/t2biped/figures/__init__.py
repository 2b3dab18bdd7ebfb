"""Every image the README and the documentation site show, rebuilt from scratch.

``t2biped figures --out docs/img`` makes its own runs with fixed seeds and
draws, deterministically where the renderer allows (matplotlib's Agg
canvas and Pillow are; the headless browser's WebGL is close to it):

=========================  =====================================================
``replay.png``             the Meshcat replay of the main job's run, true robot
                           (blue) and estimated robot (orange), shot by headless
                           Chromium (:func:`t2biped.viz.browser.screenshot`);
                           skipped, with a message, when no Chromium is found
``step.gif``               the same step animated: stick figures of the true and
                           the estimated robot, the stance sole, the true and the
                           believed ZMP (matplotlib frames, Pillow writes the GIF)
``strip_none.png``         the classic locomotion strip of one step: the robot every
``strip_state.png``        few samples, shifted, the ZMP against the sole, and the
``strip_model.png``        ZMP's path in time against the sole, samples where it
``strip_torque.png``       left the sole marked; one per noise reading, calibrated
                           preset, T2FLC + SRUKF, the paper's noise (and noise-free)
``figure3.png``            Figures 3 and 4 of :mod:`t2biped.experiments.plots`, from
``figure4.png``            a small ``filters`` run (``--seeds``, default 10) under the
                           ``model`` reading, loop driven by SRUKF + T2FLC
``walk.gif``               a 20-step preview walk on MuJoCo: both legs and feet,
                           the support polygon, the CoP (:func:`walk_gif`)
``gait_sweep.png``         the preview walk's gait sweep (redrawn from
                           :data:`GAIT_SWEEP_CSV`, else a reduced sweep)
=========================  =====================================================

Images that do not exist yet are listed in :data:`TODO` (name, what it
will show, what it waits for); no placeholder image is written for them.

From Python::

    from t2biped.figures import make_figures
    report = make_figures("docs/img", seeds=10)
    report.written, report.skipped
"""

from __future__ import annotations

import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence


from .drawing import (_reading_label, draw_stick, replay_screenshot, step_gif, stick_points,  # noqa: F401
                      strip_figure, walk_gif)

__all__ = ["IMAGES", "TODO", "STRIP_READINGS", "FiguresReport", "make_figures", "stick_points",
           "draw_stick", "strip_figure", "step_gif", "walk_gif", "walk_record", "replay_screenshot", "main_job_config",
           "strip_config", "add_figures_parser"]

#: Every image :func:`make_figures` writes, by file name, with what it shows.
IMAGES: dict[str, str] = {
    "replay.png": "Meshcat replay of the main job's run (true blue, estimate orange), headless Chromium",
    "step.gif": "the main job's step animated: true and estimated stick figures, sole, ZMP",
    "strip_none.png": "one step, noise-free, calibrated T2FLC + SRUKF",
    "strip_state.png": "one step, w added to the true state ('state' reading)",
    "strip_model.png": "one step, w only in the filter's Q ('model' reading)",
    "strip_torque.png": "one step, w as a random joint torque ('torque' reading)",
    "figure3.png": "Figure 3: true vs SRUKF-estimated joint angles ('model' reading)",
    "figure4.png": "Figure 4: MSE and time per estimator beside the paper's ('model' reading)",
    "survival.png": "walking: fraction of runs still walking at each step, noise-free, both plants",
    "typecompare.png": "T1FLC against T2FLC tuned at equal cost: held-out margin and tip rate "
                       "against plant model error, per noise reading",
    "walk.gif": "a 20-step preview walk on MuJoCo: both legs and feet, the support polygon, the CoP",
    "walk_consistency.png": "the walk under the paper's joint noise: NEES and NIS of the per-joint "
                            "filter against their chi-square bands (MuJoCo, sigma_a = 2.8)",
    "gait_sweep.png": "the preview walk's gait sweep: steps walked and min single-support margin per "
                      "step length x double support",
}
#: Where the gait sweep's heat map is redrawn from when a full sweep has been
#: run (``t2biped walk-sweep --out out/walk_sweep``, about 75 s); otherwise
#: :func:`make_figures` runs a reduced sweep (MuJoCo, :data:`REDUCED_SWEEP_STEPS`
#: steps a walk) and says so.
GAIT_SWEEP_CSV = Path("out/walk_sweep/gait_sweep.csv")
#: Steps a walk of the reduced sweep (the full sweep walks 10).
REDUCED_SWEEP_STEPS = 4
#: Steps of the walk in walk.gif.
WALK_GIF_STEPS = 20
#: The consistency figure's walk: steps, and the filter's sigma_a (rad/s^2, the one --filter-q auto
#: picks on MuJoCo; docs/walking.md); its seeds are twice --seeds (20 by default).
CONSISTENCY_STEPS = 10
CONSISTENCY_ACCEL_STD = 2.8
#: Where the T1-against-T2 figure is redrawn from when that study has been run
#: (``t2biped compare-types --out out/typecompare``, ~15 min); otherwise
#: :func:`make_figures` skips that image, and says so, rather than draw a
#: weaker study under the same name.
TYPECOMPARE_CSV = Path("out/typecompare/typecompare.csv")

#: Images the site will show once their experiment exists: (file name, what
#: it will show, what it waits for). Add a drawing function and an entry in
#: :data:`IMAGES` when the experiment lands, and remove it from here.
TODO: list[tuple[str, str, str]] = []

#: Noise readings of the strips, in order; None is the noise-free run.
STRIP_READINGS: tuple[str | None, ...] = (None, "state", "model", "torque")

#: Why Figure 4's runs fail where they do: the README's finding, not a fault here.
FAILED_RUNS_NOTE = ("Figure 4 counts them: the bootstrap particle filter diverges under the paper's noise, "
                    "as docs/results.md reports")

#: Seed of every single run drawn here (the README's main job uses seed 0).
SEED = 0



# ---------------------------------------------------------------------------
# runs
# ---------------------------------------------------------------------------

def main_job_config():
    """The README's first command: T2FLC + SRUKF, calibrated, paper noise, ``model`` reading."""
    from .sim import SimConfig

    return SimConfig(controller="t2flc", estimator="srukf", preset="calibrated",
                     process_noise=1e-3, measurement_noise=1e-3, process_noise_on="model")


def strip_config(reading: str | None):
    """The strip's run: calibrated T2FLC + SRUKF, the paper's noise under ``reading``
    (None: noise-free)."""
    from .sim import SimConfig

    if reading is None:
        return SimConfig(controller="t2flc", estimator="srukf", preset="calibrated",
                         process_noise=0.0, measurement_noise=0.0)
    return SimConfig(controller="t2flc", estimator="srukf", preset="calibrated",
                     process_noise=1e-3, measurement_noise=1e-3, process_noise_on=reading)


# ---------------------------------------------------------------------------
# stick figures
# ---------------------------------------------------------------------------

def walk_record(steps: int = WALK_GIF_STEPS, plant: str = "mujoco"):
    """The noise-free preview walk of ``steps`` steps on ``plant`` (its run record)."""
    from .gait import GaitParams
    from .sim import SimConfig, simulate

    return simulate(SimConfig(controller="ctc", estimator="none", process_noise=0.0, measurement_noise=0.0,
                              plant=plant, gait_name="preview", gait=GaitParams(steps=int(steps))), SEED)


def gait_sweep_rows(progress: Callable[[str], None] | None = None) -> tuple[list[dict[str, Any]], str]:
    """The gait sweep's rows, read from :data:`GAIT_SWEEP_CSV` when a full sweep is there, else a reduced
    sweep (MuJoCo, :data:`REDUCED_SWEEP_STEPS` steps a walk, the default grid); and where they came from."""
    from .experiments.gait_sweep import gait_sweep

    if GAIT_SWEEP_CSV.is_file():
        import csv

        numbers = ("step_length", "step_time", "double_support_fraction", "double_support", "com_height",
                   "min_margin_single", "max_flat_foot_pitch_deg", "speed")
        integers = ("steps", "steps_walked", "scuffs")
        flags = ("fell", "reachable")
        rows = []
        for row in csv.DictReader(GAIT_SWEEP_CSV.open()):
            out: dict[str, Any] = dict(row)
            for k in numbers:
                if k in out:
                    out[k] = float(out[k]) if out[k] not in ("", None) else math.nan
            for k in integers:
                if k in out:
                    out[k] = int(float(out[k]))
            for k in flags:
                if k in out:
                    out[k] = str(out[k]).strip().lower() in ("true", "1")
            rows.append(out)
        return rows, f"redrawn from {GAIT_SWEEP_CSV}"
    rows = gait_sweep(plants=("mujoco",), steps=REDUCED_SWEEP_STEPS)
    return rows, (f"a reduced sweep: MuJoCo, {REDUCED_SWEEP_STEPS} steps a walk (the full one: "
                  f"`t2biped walk-sweep --out {GAIT_SWEEP_CSV.parent}`, then `t2biped figures --only gait_sweep.png`)")


# ---------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------

@dataclass
class FiguresReport:
    """What :func:`make_figures` did: files written, images skipped (name -> why),
    runs made and how many failed."""

    written: list[Path] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    runs: int = 0
    runs_failed: int = 0
    failed: list[str] = field(default_factory=list)
    """One line per failed run: which run, and why."""
    wall_s: float = 0.0


class _Bar:
    """Progress on stderr: a tqdm bar on a terminal; without one (a log, CI), plain lines.

    ``enabled``: True or False forces the bar on or off; None shows the bar
    on a terminal and writes a line per image and per tenth of the runs
    otherwise.
    """

    def __init__(self, total: int, enabled: bool | None) -> None:
        from tqdm.auto import tqdm

        self.failed = 0
        self.total, self.done = total, 0
        self.lines = enabled is None and not sys.stderr.isatty()
        self.bar = tqdm(total=total, desc="figures", unit="run", file=sys.stderr, dynamic_ncols=True,
                        disable=None if enabled is None else not enabled, smoothing=0.1)
        self.image = ""

    def _line(self, text: str) -> None:
        if self.lines:
            print(f"figures: {text}", file=sys.stderr, flush=True)

    def runs(self, n: int, failed: int = 0) -> None:
        self.failed += failed
        tenth = max(1, self.total // 10)
        before, self.done = self.done, self.done + n
        if self.done // tenth > before // tenth or self.done == self.total:
            self._line(f"{self.done} of {self.total} runs ({self.failed} failed)")
        self.bar.update(n)
        self._postfix()

    def drawing(self, name: str) -> None:
        self.image = name
        if name != "done":
            self._line(f"{name}...")
        self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix_str(f"failed={self.failed} image={self.image}", refresh=True)

    def write(self, line: str) -> None:
        """Print ``line`` on stdout above the bar (not into it)."""
        self.bar.write(line, file=sys.stdout)

    def close(self) -> None:
        self.bar.close()


def make_figures(out: str | Path = "docs/img", *, seeds: int = 10, frame_step: int = 1,
                 estimators: Sequence[str] | None = None, only: Sequence[str] | None = None,
                 progress: bool | None = None, log: Callable[[str], None] | None = print) -> FiguresReport:
    """Write every image of :data:`IMAGES` (or those in ``only``) into ``out``.

    ``seeds``: runs per estimator of Figures 3 and 4; ``estimators``: those
    of Figure 4 (default all of :data:`t2biped.experiments.filters.FILTERS`);
    ``frame_step``: one GIF frame every that many samples. ``progress``: a
    tqdm bar on stderr (runs done, failed, ETA); None shows it on a terminal
    only. ``log`` gets one line per image written or skipped.
    """
    import time

    from .experiments.filters import FILTERS, figure3_record, filters_rows, filters_specs
    from .experiments.output import ensure_dir
    from .experiments.plots import figure3, figure4, placeholder_figure
    from .experiments.runner import Backend, GridResult, run_grid
    from .sim import simulate

    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if frame_step < 1:
        raise ValueError(f"--frame-step must be >= 1, got {frame_step}")
    wanted = list(IMAGES) if only is None else list(only)
    for name in wanted:
        if name not in IMAGES:
            raise ValueError(f"--only: unknown image {name!r}; choose from {', '.join(IMAGES)}")
    estimators = list(FILTERS if estimators is None else estimators)
    for est in estimators:
        if est not in FILTERS:
            raise ValueError(f"--estimators: unknown estimator {est!r}; choose from {', '.join(FILTERS)}")
    out_dir = ensure_dir(out)
    report = FiguresReport()
    t0 = time.perf_counter()

    need_main = any(n in wanted for n in ("replay.png", "step.gif"))
    strips = [r for r in STRIP_READINGS if f"strip_{r or 'none'}.png" in wanted]
    need_filters = any(n in wanted for n in ("figure3.png", "figure4.png"))
    specs = []
    if need_filters:
        specs = filters_specs(estimators, range(SEED, SEED + seeds), controller="t2flc", preset="paper",
                              noise=1e-3, driver="srukf", sim_extra={"process_noise_on": "model"})
    bar = _Bar(int(need_main) + len(strips) + len(specs), progress)
    # print goes above the bar; any other logger is called as it is.
    say = bar.write if log is print else (log or (lambda _line: None))

    def wrote(path: Path) -> None:
        report.written.append(path)
        say(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB)")

    try:
        if need_main:
            bar.drawing("main job")
            record = simulate(main_job_config(), SEED)
            report.runs += 1
            bar.runs(1)
            if "step.gif" in wanted:
                bar.drawing("step.gif")
                wrote(step_gif(record, out_dir / "step.gif", frame_step=frame_step,
                               title="T2FLC + SRUKF (calibrated), w, v ~ N(0, 1e-3 I), 'model' reading"))
            if "replay.png" in wanted:
                bar.drawing("replay.png")
                shot = replay_screenshot(record, out_dir / "replay.png")
                if shot is None:
                    why = ("no Chromium found (Debian: apt-get install chromium, or set "
                           "T2BIPED_CHROMIUM); the replay screenshot needs a headless browser")
                    report.skipped["replay.png"] = why
                    say(f"skipped {out_dir / 'replay.png'}: {why}")
                else:
                    wrote(shot)
        for reading in strips:
            name = f"strip_{reading or 'none'}.png"
            bar.drawing(name)
            record = simulate(strip_config(reading), SEED)
            report.runs += 1
            bar.runs(1)
            wrote(strip_figure(record, out_dir / name,
                               title=f"T2FLC + SRUKF (calibrated), {_reading_label(reading)}, seed {SEED}"))
        if need_filters:
            bar.drawing("figures 3-4")
            backend = Backend(jobs=1)
            results = []
            for spec in specs:  # one at a time, so that the bar moves with every run
                with warnings.catch_warnings():
                    # The bootstrap PF diverges (README, Figure 4): its overflows
                    # are the expected result, counted as failed runs, not news.
                    warnings.simplefilter("ignore", RuntimeWarning)
                    grid = run_grid([spec], backend, progress=False)
                r = grid.results[0]
                r.index = len(results)
                results.append(r)
                report.runs += 1
                if not r.ok:
                    report.runs_failed += 1
                    report.failed.append(r.describe_failure())
                bar.runs(1, 0 if r.ok else 1)
            grid = GridResult(results=results, wall_s=time.perf_counter() - t0, backend=backend.describe(),
                              n_workers=1)
            if "figure3.png" in wanted:
                bar.drawing("figure3.png")
                fig_est = "srukf" if "srukf" in estimators else estimators[0]
                rec3 = figure3_record(grid, fig_est)
                path3 = out_dir / "figure3.png"
                if rec3 is None:
                    wrote(placeholder_figure(path3, "Figure 3", f"every {fig_est.upper()} run failed"))
                else:
                    wrote(figure3(rec3, path3, estimator=fig_est,
                                  title_extra=", T2FLC (paper), w, v ~ N(0, 0.001), 'model' reading, "
                                              "loop driven by SRUKF"))
            if "figure4.png" in wanted:
                bar.drawing("figure4.png")
                rows = filters_rows(grid, estimators, controller="t2flc", preset="paper", noise=1e-3,
                                    n_particles=200, driver="srukf")
                wrote(figure4(rows, out_dir / "figure4.png"))
        if "survival.png" in wanted:
            bar.drawing("survival.png")
            from .experiments.walk import run_walk, survival_figure

            walk = run_walk(2, steps=10, noise=0.0, presets=("calibrated",), readings=("model",),
                            plants=("rigid", "mujoco"), backend=Backend(jobs=1), progress=False, store=None)
            report.runs += len(walk.grid.results)
            wrote(survival_figure(walk.rows, out_dir / "survival.png"))
        if "typecompare.png" in wanted:
            bar.drawing("typecompare.png")
            from .experiments.typecompare import _figure as typecompare_figure

            if TYPECOMPARE_CSV.is_file():
                import csv

                rows = [{k: (float(v) if k not in ("reading", "controller", "type", "preset_file") else v)
                         for k, v in row.items()} for row in csv.DictReader(TYPECOMPARE_CSV.open())]
                say(f"typecompare.png: redrawn from {TYPECOMPARE_CSV}")
                wrote(typecompare_figure(rows, out_dir / "typecompare.png"))
            else:
                # A reduced study would draw a weaker picture under the same name: never that.
                why = (f"no finished study at {TYPECOMPARE_CSV}; run `t2biped compare-types --out "
                       f"{TYPECOMPARE_CSV.parent}` (about 15 min on 2 cores) and then `t2biped figures "
                       "--only typecompare.png`")
                report.skipped["typecompare.png"] = why
                say(f"skipped {out_dir / 'typecompare.png'}: {why}")
        if "walk.gif" in wanted:
            bar.drawing("walk.gif")
            rec = walk_record(WALK_GIF_STEPS, "mujoco")
            report.runs += 1
            s = rec.meta["walk"]
            wrote(walk_gif(rec, out_dir / "walk.gif", frame_step=max(4, frame_step),
                           title=f"preview gait, computed torque, MuJoCo: {s['steps_walked']} of "
                                 f"{s['steps_planned']} steps, min single-support CoP margin "
                                 f"{1000 * s['min_margin_single']:.0f} mm"))
        if "walk_consistency.png" in wanted:
            bar.drawing("walk_consistency.png")
            from .walk_consistency import plot_consistency, walk_runs
            from .walk_sensing import WalkSensing

            walks = walk_runs(CONSISTENCY_STEPS, 2 * seeds, "mujoco", "joint-kf",
                              sensing=WalkSensing(filter_accel_std=CONSISTENCY_ACCEL_STD))
            report.runs += len(walks)
            wrote(plot_consistency(walks, out_dir / "walk_consistency.png",
                                   title=f"MuJoCo, joint-kf, sigma_a = {CONSISTENCY_ACCEL_STD:g} rad/s^2, "
                                         f"{len(walks)} seeds, {CONSISTENCY_STEPS} steps"))
        if "gait_sweep.png" in wanted:
            bar.drawing("gait_sweep.png")
            from .experiments.gait_sweep import gait_sweep_figure

            rows, source = gait_sweep_rows()
            say(f"gait_sweep.png: {source}")
            report.runs += 0 if source.startswith("redrawn") else len(rows)
            wrote(gait_sweep_figure(rows, out_dir / "gait_sweep.png"))
        bar.drawing("done")
        for name, what, waits in TODO:
            say(f"not yet: {name} ({what}; waits for {waits})")
    finally:
        bar.close()
    report.wall_s = time.perf_counter() - t0
    return report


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
    from .argtypes import int_at_least, path_arg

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
