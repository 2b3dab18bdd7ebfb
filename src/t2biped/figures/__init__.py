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
``walk.gif``               the main job's 10-step walk on MuJoCo: both legs and feet,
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
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from ._progress import _Bar
from .drawing import _reading_label, draw_stick, replay_screenshot, step_gif, stick_points, strip_figure, walk_gif  # noqa: F401

# Imports inside functions are lazy on purpose: `t2biped figures --help` imports this package, and each image
# step loads its own code (matplotlib, the experiments) when it draws.

__all__ = ["IMAGES", "TODO", "STRIP_READINGS", "FiguresReport", "make_figures", "stick_points",
           "draw_stick", "strip_figure", "step_gif", "walk_gif", "walk_record", "replay_screenshot", "main_job_config",
           "strip_config"]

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
    "walk_survival.png": "the walk grid: survival over 10 steps on MuJoCo, every configuration, both readings, "
                         "100 seeds, Wilson 95 % bands (redrawn from docs/data/walk_grid_mujoco.csv)",
    "walk.gif": "the main job's walk (T2FLC on SRUKF predictions, the paper's joint noise, MuJoCo, 10 steps): "
                "both legs and feet, the support polygon, the CoP",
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
#: The walk grid walk_survival.png is redrawn from (``t2biped walk --gait preview --steps 10 --seeds 100
#: --plants mujoco``'s walk.csv, shipped with the docs).
WALK_GRID_CSV = Path("docs/data/walk_grid_mujoco.csv")
#: Steps of the walk in walk.gif.
WALK_GIF_STEPS = 10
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
    from ..sim import SimConfig

    return SimConfig(controller="t2flc", estimator="srukf", preset="calibrated",
                     process_noise=1e-3, measurement_noise=1e-3, process_noise_on="model")


def strip_config(reading: str | None):
    """The strip's run: calibrated T2FLC + SRUKF, the paper's noise under ``reading``
    (None: noise-free)."""
    from ..sim import SimConfig

    if reading is None:
        return SimConfig(controller="t2flc", estimator="srukf", preset="calibrated",
                         process_noise=0.0, measurement_noise=0.0)
    return SimConfig(controller="t2flc", estimator="srukf", preset="calibrated",
                     process_noise=1e-3, measurement_noise=1e-3, process_noise_on=reading)


# ---------------------------------------------------------------------------
# stick figures
# ---------------------------------------------------------------------------

def walk_record(steps: int = WALK_GIF_STEPS, plant: str = "mujoco"):
    """The main job's walk (``t2biped run``'s defaults): T2FLC (walk preset) on SRUKF predictions, the paper's
    joint noise with the trunk IMU, ``model`` reading, ``steps`` steps on ``plant``; its run record."""
    from ..gaits.paper_step import GaitParams
    from ..sim import SimConfig, simulate

    return simulate(SimConfig(controller="t2flc", estimator="srukf", preset="walk", process_noise=1e-3,
                              measurement_noise=1e-3, process_noise_on="model", plant=plant, gait_name="preview",
                              gait=GaitParams(steps=int(steps))), SEED)


def gait_sweep_rows(progress: Callable[[str], None] | None = None) -> tuple[list[dict[str, Any]], str]:
    """The gait sweep's rows, read from :data:`GAIT_SWEEP_CSV` when a full sweep is there, else a reduced
    sweep (MuJoCo, :data:`REDUCED_SWEEP_STEPS` steps a walk, the default grid); and where they came from."""
    from ..experiments.gait_sweep import gait_sweep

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


@dataclass
class _Job:
    """One :func:`make_figures` call: where the images go, which are wanted, the bar, the report."""

    out_dir: Path
    wanted: list[str]
    seeds: int
    frame_step: int
    estimators: list[str]
    report: FiguresReport
    bar: _Bar
    say: Callable[[str], None]
    t0: float

    def wants(self, name: str) -> bool:
        return name in self.wanted

    def drawing(self, name: str) -> None:
        self.bar.drawing(name)

    def ran(self, n: int = 1) -> None:
        """``n`` runs made outside the bar's count."""
        self.report.runs += n

    def wrote(self, path: Path) -> None:
        self.report.written.append(path)
        self.say(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB)")

    def skipped(self, name: str, why: str) -> None:
        self.report.skipped[name] = why
        self.say(f"skipped {self.out_dir / name}: {why}")


def _checked_options(seeds: int, frame_step: int, estimators: Sequence[str] | None,
                     only: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """The images wanted and the estimators of Figure 4; a bad option raises ValueError naming it."""
    from ..experiments.filters import FILTERS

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
    return wanted, estimators


def _main_job_images(job: _Job) -> None:
    """step.gif and replay.png, from one run of the README's main job."""
    from ..sim import simulate

    job.drawing("main job")
    record = simulate(main_job_config(), SEED)
    job.ran()
    job.bar.runs(1)
    if job.wants("step.gif"):
        job.drawing("step.gif")
        job.wrote(step_gif(record, job.out_dir / "step.gif", frame_step=job.frame_step,
                           title="T2FLC + SRUKF (calibrated), w, v ~ N(0, 1e-3 I), 'model' reading"))
    if job.wants("replay.png"):
        job.drawing("replay.png")
        shot = replay_screenshot(record, job.out_dir / "replay.png")
        if shot is None:
            job.skipped("replay.png", "no Chromium found (Debian: apt-get install chromium, or set "
                                      "T2BIPED_CHROMIUM); the replay screenshot needs a headless browser")
        else:
            job.wrote(shot)


def _strip_images(job: _Job, strips: list[str | None]) -> None:
    """One strip figure per noise reading of ``strips``, one run each."""
    from ..sim import simulate

    for reading in strips:
        name = f"strip_{reading or 'none'}.png"
        job.drawing(name)
        record = simulate(strip_config(reading), SEED)
        job.ran()
        job.bar.runs(1)
        job.wrote(strip_figure(record, job.out_dir / name,
                               title=f"T2FLC + SRUKF (calibrated), {_reading_label(reading)}, seed {SEED}"))


def _filters_grid(job: _Job, specs: list) -> Any:
    """The ``filters`` runs of Figures 3 and 4, one at a time so that the bar moves with every run."""
    from ..experiments.runner import Backend, GridResult, run_grid

    backend = Backend(jobs=1)
    results = []
    for spec in specs:
        with warnings.catch_warnings():
            # The bootstrap PF diverges (README, Figure 4): its overflows
            # are the expected result, counted as failed runs, not news.
            warnings.simplefilter("ignore", RuntimeWarning)
            grid = run_grid([spec], backend, progress=False)
        r = grid.results[0]
        r.index = len(results)
        results.append(r)
        job.ran()
        if not r.ok:
            job.report.runs_failed += 1
            job.report.failed.append(r.describe_failure())
        job.bar.runs(1, 0 if r.ok else 1)
    return GridResult(results=results, wall_s=time.perf_counter() - job.t0, backend=backend.describe(),
                      n_workers=1)


def _filters_images(job: _Job, specs: list) -> None:
    """figure3.png and figure4.png, from one small ``filters`` grid."""
    from ..experiments.configs import figure3_estimator
    from ..experiments.filters import figure3_record, filters_rows
    from ..experiments.plots import figure3, figure4, placeholder_figure

    job.drawing("figures 3-4")
    grid = _filters_grid(job, specs)
    estimators = job.estimators
    if job.wants("figure3.png"):
        job.drawing("figure3.png")
        fig_est = figure3_estimator(estimators)
        rec3 = figure3_record(grid, fig_est)
        path3 = job.out_dir / "figure3.png"
        if rec3 is None:
            job.wrote(placeholder_figure(path3, "Figure 3", f"every {fig_est.upper()} run failed"))
        else:
            job.wrote(figure3(rec3, path3, estimator=fig_est,
                              title_extra=", T2FLC (paper), w, v ~ N(0, 0.001), 'model' reading, "
                                          "loop driven by SRUKF"))
    if job.wants("figure4.png"):
        job.drawing("figure4.png")
        rows = filters_rows(grid, estimators, controller="t2flc", preset="paper", noise=1e-3,
                            n_particles=200, driver="srukf")
        job.wrote(figure4(rows, job.out_dir / "figure4.png"))


def _survival_image(job: _Job) -> None:
    from ..experiments.runner import Backend
    from ..experiments.walk import run_walk, survival_figure

    job.drawing("survival.png")
    walk = run_walk(2, steps=10, noise=0.0, presets=("calibrated",), readings=("model",),
                    plants=("rigid", "mujoco"), backend=Backend(jobs=1), progress=False, store=None)
    job.ran(len(walk.grid.results))
    job.wrote(survival_figure(walk.rows, job.out_dir / "survival.png"))


def _typecompare_image(job: _Job) -> None:
    """Redrawn from a finished study's table; never from a reduced study under the same name."""
    job.drawing("typecompare.png")
    from ..experiments.typecompare import _figure as typecompare_figure

    if TYPECOMPARE_CSV.is_file():
        import csv

        rows = [{k: (float(v) if k not in ("reading", "controller", "type", "preset_file") else v)
                 for k, v in row.items()} for row in csv.DictReader(TYPECOMPARE_CSV.open())]
        job.say(f"typecompare.png: redrawn from {TYPECOMPARE_CSV}")
        job.wrote(typecompare_figure(rows, job.out_dir / "typecompare.png"))
    else:
        job.skipped("typecompare.png", f"no finished study at {TYPECOMPARE_CSV}; run `t2biped compare-types --out "
                                       f"{TYPECOMPARE_CSV.parent}` (about 15 min on 2 cores) and then `t2biped "
                                       "figures --only typecompare.png`")


def _walk_survival_image(job: _Job) -> None:
    """Redrawn from the 100-seed MuJoCo walk grid's table shipped with the docs; never from a reduced grid."""
    job.drawing("walk_survival.png")
    from ..experiments.plots import survival_figure

    if WALK_GRID_CSV.is_file():
        import csv
        import json

        def parse(key: str, value: str) -> Any:
            if key.startswith("survival"):
                return json.loads(value.replace("nan", "NaN")) if value else []  # Python json reads NaN
            if key in ("n_ok", "steps"):
                return int(value or 0)
            return float(value) if key == "noise" else value

        rows = [{k: parse(k, v) for k, v in row.items()} for row in csv.DictReader(WALK_GRID_CSV.open())]
        job.say(f"walk_survival.png: redrawn from {WALK_GRID_CSV}")
        job.wrote(survival_figure([r for r in rows if not r["skipped"]], job.out_dir / "walk_survival.png"))
    else:
        job.skipped("walk_survival.png", f"no walk grid at {WALK_GRID_CSV}; run `t2biped walk --gait preview "
                                         "--steps 10 --seeds 100 --plants mujoco` (about 30 min on 2 cores) and "
                                         "copy its walk.csv there")


def _walk_gif(job: _Job) -> None:
    job.drawing("walk.gif")
    rec = walk_record(WALK_GIF_STEPS, "mujoco")
    job.ran()
    s = rec.meta["walk"]
    job.wrote(walk_gif(rec, job.out_dir / "walk.gif", frame_step=max(4, job.frame_step),
                       title=f"T2FLC on SRUKF, paper noise, MuJoCo: {s['steps_walked']}/{s['steps_planned']} steps, "
                             f"min margin {1000 * s['min_margin_single']:.0f} mm"))


def _consistency_image(job: _Job) -> None:
    job.drawing("walk_consistency.png")
    from ..walk.consistency import plot_consistency, walk_runs
    from ..walk.sensing import WalkSensing

    walks = walk_runs(CONSISTENCY_STEPS, 2 * job.seeds, "mujoco", "joint-kf",
                      sensing=WalkSensing(filter_accel_std=CONSISTENCY_ACCEL_STD))
    job.ran(len(walks))
    job.wrote(plot_consistency(walks, job.out_dir / "walk_consistency.png",
                               title=f"MuJoCo, joint-kf, sigma_a = {CONSISTENCY_ACCEL_STD:g} rad/s^2, "
                                     f"{len(walks)} seeds, {CONSISTENCY_STEPS} steps"))


def _gait_sweep_image(job: _Job) -> None:
    job.drawing("gait_sweep.png")
    from ..experiments.gait_sweep import gait_sweep_figure

    rows, source = gait_sweep_rows()
    job.say(f"gait_sweep.png: {source}")
    job.ran(0 if source.startswith("redrawn") else len(rows))
    job.wrote(gait_sweep_figure(rows, job.out_dir / "gait_sweep.png"))


#: The images drawn after the runs the bar counts, in order, by file name.
_LATER_IMAGES: dict[str, Callable[[_Job], None]] = {
    "survival.png": _survival_image,
    "typecompare.png": _typecompare_image,
    "walk.gif": _walk_gif,
    "walk_survival.png": _walk_survival_image,
    "walk_consistency.png": _consistency_image,
    "gait_sweep.png": _gait_sweep_image,
}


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
    from ..experiments.filters import filters_specs
    from ..experiments.output import ensure_dir

    wanted, estimators = _checked_options(seeds, frame_step, estimators, only)
    out_dir = ensure_dir(out)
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
    job = _Job(out_dir, wanted, seeds, frame_step, estimators, FiguresReport(), bar, say, t0)
    try:
        if need_main:
            _main_job_images(job)
        _strip_images(job, strips)
        if need_filters:
            _filters_images(job, specs)
        for name, draw in _LATER_IMAGES.items():
            if job.wants(name):
                draw(job)
        bar.drawing("done")
        for name, what, waits in TODO:
            say(f"not yet: {name} ({what}; waits for {waits})")
    finally:
        bar.close()
    job.report.wall_s = time.perf_counter() - t0
    return job.report
