"""The walk's measurements, printed: the noise-free bench, its variants, and the walk under noise
with each estimator (and ``--filter-q auto``), over seeds. ``python -m t2biped.walk.measure``
(``--variants``, ``--noise STEPS SEEDS [ESTIMATORS] [PLANT] [ACCEL_STD|auto|auto-CRITERION] ...``);
the numbers of docs/walking.md come from it.
"""

from __future__ import annotations

import numpy as np

from ..gaits.preview import PreviewGaitParams
from ..loop.registry import estimator_kind
from ..sim import SimConfig
from .consistency import CRITERIA, auto_walk_sensing, format_choice, format_runs
from .loop import PHASES, format_walk, walk_preview
from .readings import walk_torque_variance
from .sensing import N_CHANNELS, WalkSensing, nees_band

__all__ = ["bench_walk", "measure_variants", "measure_noise", "measure_readings", "VARIANTS"]


def bench_walk(steps: int = 20, plants: tuple[str, ...] = ("mujoco", "rigid")) -> str:
    """The 20-step measurement on each plant (not a timed test): `python -m t2biped.walk.measure`."""
    return "\n".join(format_walk(walk_preview(PreviewGaitParams(steps=steps), plant)) for plant in plants)


#: The settings of the table in docs/walking.md: (step length, single support, double support, feed-forward).
VARIANTS = ((0.10, 1.0, 0.25, "midpoint"), (0.10, 1.0, 0.25, "sample"), (0.06, 0.6, 0.2, "midpoint"),
            (0.08, 0.6, 0.2, "midpoint"), (0.10, 0.6, 0.2, "midpoint"), (0.12, 1.0, 0.25, "midpoint"),
            (0.10, 0.4, 0.2, "midpoint"), (0.10, 0.3, 0.1, "midpoint"), (0.14, 1.0, 0.25, "midpoint"))


def measure_variants(steps: int = 20, plants: tuple[str, ...] = ("mujoco", "rigid")) -> str:
    """One line per setting of :data:`VARIANTS` and plant: `python -m t2biped.walk.measure --variants`."""
    lines = ["step  single double ff        plant   walked  min SS margin  max flat-foot pitch  scuffs"]
    for L, ss, ds, ff in VARIANTS:
        for plant in plants:
            try:
                r = walk_preview(PreviewGaitParams(steps=steps, step_length=L, single_support=ss,
                                                   double_support=ds), plant, feedforward=ff)
            except ValueError as exc:
                lines.append(f"{L:.2f}  {ss:.2f}   {ds:.2f}   {ff:<9} {plant:<7} cannot plan: {exc}")
                continue
            s = r.summary
            lines.append(f"{L:.2f}  {ss:.2f}   {ds:.2f}   {ff:<9} {plant:<7} {s['steps_walked']:>2}/{steps}   "
                         f"{s['min_margin_single']:.4f} m       {s['max_flat_foot_pitch_deg']:.3f} deg"
                         f"            {s['scuffs']}")
    return "\n".join(lines)


def _accel_text(a) -> str:
    """sigma_a as printed: a number, or one per channel."""
    return "[" + ", ".join(f"{x:g}" for x in np.atleast_1d(a)) + "]" if np.ndim(a) else f"{float(a):g}"


def measure_noise(steps: int = 10, seeds: int = 20, estimators: tuple[str, ...] = ("none", "joint-kf", "srukf"),
                  plant: str = "mujoco", measurement_noise: float = 1e-3, sensing: WalkSensing | None = None,
                  gait: PreviewGaitParams | None = None, first_seed: int = 0, filter_q: str | None = None) -> str:
    """The walk under noise, one line per estimator over seeds ``first_seed ..``: steps walked, margins, NEES.

    ``python -m t2biped.walk.measure --noise STEPS SEEDS [ESTIMATORS] [PLANT] [ACCEL_STD|auto|auto-CRITERION]
    [ACCEL_STD_DOUBLE] [FIRST_SEED]`` (with ``auto``, ACCEL_STD_DOUBLE is a placeholder: give ``-``).
    NEES columns: the mean over every sample of every run, the share of
    samples whose NEES lies in the single-run 95 % band chi^2_14, and the
    share of samples (while every run is up) whose average over the runs
    lies in the Monte Carlo band chi^2_(14 R) / R. ``filter_q`` 'auto'
    (the default rule, per channel by the NEES; or 'auto-nis', 'auto-nees', 'auto-channel-nis'): sigma_a is first chosen on the training seeds
    (:func:`t2biped.walk.consistency.auto_walk_sensing`, with the first
    filter of ``estimators``), its table printed, and every estimator then
    walks the evaluation seeds with it. NIS columns (the
    update's r^T S^-1 r, measurement dimension 14, the same bands): its mean,
    the share of samples in the single-run band, the share whose run average
    lies in the Monte Carlo band.
    """
    g = (PreviewGaitParams() if gait is None else gait).replace(steps=steps)
    sn = WalkSensing() if sensing is None else sensing
    head = []
    if filter_q is not None:
        if filter_q != "auto" and not (filter_q.startswith("auto-") and filter_q[5:] in CRITERIA):
            raise ValueError(f"filter_q must be 'auto' or 'auto-' and one of {CRITERIA}, got {filter_q!r}")
        trained = next((e for e in estimators if estimator_kind(e).filters), "joint-kf")
        sn, choice = auto_walk_sensing(g, plant, trained, measurement_noise, sn,
                                       criterion=filter_q[5:] or None)
        head = [format_choice(choice)]
    lines = head + [f"{steps} steps, {seeds} seeds (from {first_seed}), plant {plant}, joint noise variance "
             f"{measurement_noise:g}, IMU pitch {sn.imu_pitch_std:g} rad, gyro {sn.imu_gyro_std:g} rad/s, filter "
             f"accel std {_accel_text(sn.accel_std(False))} rad/s^2 (double support {_accel_text(sn.accel_std(True))})",
             "estimator  walked-all  steps-walked(min/median)  min-SS-margin(all/median)  NEES-mean  in-band  "
             "MC-in-band  NEES(stand/single/double)  NIS-mean  NIS-in-band  NIS-MC-in-band  rms-angle  rms-rate  falls-at(s)"]
    for est in estimators:
        rs = [walk_preview(g, plant, measurement_noise=measurement_noise, sensing=sn, estimator=est, seed=s)
              for s in range(first_seed, first_seed + seeds)]
        S = [r.summary for r in rs]
        walked = [x["steps_walked"] for x in S]
        margins = np.array([x["min_margin_single"] for x in S])
        margins = margins[np.isfinite(margins)] if np.isfinite(margins).any() else np.array([np.nan])
        e_all = np.concatenate([r.arrays["nees"] for r in rs])
        n_up = min(len(r.arrays["nees"]) for r in rs)
        mc = np.mean([r.arrays["nees"][:n_up] for r in rs], axis=0)
        mc_nis = np.mean([r.arrays["nis"][:n_up] for r in rs], axis=0)
        nis_all = np.concatenate([r.arrays["nis"] for r in rs])
        lo, hi = nees_band(2 * N_CHANNELS, len(rs))
        falls = sorted(round(x["fall_time"], 2) for x in S if x["fell"])
        e_ph = np.concatenate([r.plan.phase[:len(r.arrays["nees"])] for r in rs])
        by_phase = "/".join(f"{np.mean(e_all[e_ph == ph]):.1f}" if (e_ph == ph).any() else "-" for ph in PHASES)
        lines.append(f"{est:<10} {sum(w == steps for w in walked):>3}/{seeds}      {min(walked):>2} / "
                     f"{float(np.median(walked)):>4.1f}               "
                     f"{np.nanmin(margins):.4f} / {np.nanmedian(margins):.4f} m         {np.mean(e_all):7.2f}    "
                     f"{np.mean([x['nees_in_band'] for x in S]):.3f}    {np.mean((mc >= lo) & (mc <= hi)):.3f}     "
                     f"{by_phase:<24} {np.mean(nis_all):7.2f}   {np.mean([x['nis_in_band'] for x in S]):.3f}        "
                     f"{np.mean((mc_nis >= lo) & (mc_nis <= hi)):.3f}          "
                     f"{np.mean([x['rms_error_angles'] for x in S]):.2e}  "
                     f"{np.mean([x['rms_error_rates'] for x in S]):.2e}  {falls[:8]}{' ...' if len(falls) > 8 else ''}")
    return "\n".join(lines)


def measure_readings(steps: int = 10, seeds: int = 10, plant: str = "mujoco", estimator: str = "srukf",
                     model_error: float = 0.1) -> str:
    """The walk under the ``torque`` reading (the paper loop's scale) and under model error, with the
    filters' sigma_a chosen by ``--filter-q auto`` (training seeds 1000-1004), over seeds 0 ..:
    ``python -m t2biped.walk.measure --readings STEPS SEEDS [PLANT] [ESTIMATOR] [MODEL_ERROR]``."""

    g = PreviewGaitParams(steps=steps)
    sn, choice = auto_walk_sensing(g, plant, estimator)
    tv = walk_torque_variance(SimConfig(gait_name="preview", controller="ctc", process_noise_on="torque"))
    lines = [format_choice(choice).splitlines()[0]]
    for name, kw in (("model", {}), ("torque (paper scale)", {"torque_noise": tv}),
                     (f"model error {model_error:g}", {"model_error": model_error})):
        rs = [walk_preview(g, plant, measurement_noise=1e-3, sensing=sn, estimator=estimator, seed=s, **kw)
              for s in range(seeds)]
        falls = sorted(round(r.summary["fall_time"], 2) for r in rs if r.summary["fell"])
        lines.append(f"{plant}, {estimator}, {name}: {format_runs(rs)}; falls at {falls}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--readings" in sys.argv:
        args = [a for a in sys.argv[1:] if a != "--readings"]
        print(measure_readings(int(args[0]), int(args[1]), *(args[2:4]), *(float(a) for a in args[4:5])))
        sys.exit(0)
    if "--noise" in sys.argv:
        args = [a for a in sys.argv[1:] if a != "--noise"]
        steps, seeds = (int(args[0]) if args else 10), (int(args[1]) if len(args) > 1 else 20)
        ests = tuple(args[2].split(",")) if len(args) > 2 else ("none", "joint-kf", "srukf")
        where = args[3] if len(args) > 3 else "mujoco"
        auto = args[4] if len(args) > 4 and args[4].startswith("auto") else None  # --filter-q auto
        sens = WalkSensing(filter_accel_std=float(args[4]),
                           filter_accel_std_double=float(args[5]) if len(args) > 5 else None) \
            if len(args) > 4 and auto is None else None
        first = int(args[6]) if len(args) > 6 else 0
        print(measure_noise(steps, seeds, ests, where, sensing=sens, first_seed=first, filter_q=auto))
        sys.exit(0)
    args = [a for a in sys.argv[1:] if a != "--variants"]
    n = int(args[0]) if args else 20
    which = tuple(args[1].split(",")) if len(args) > 1 else ("mujoco", "rigid")
    print(measure_variants(n, which) if "--variants" in sys.argv else bench_walk(n, which))
