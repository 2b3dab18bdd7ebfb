"""Benchmark of the estimators (``t2biped bench estimators``).

Microseconds per predict + update step for SRUKF, UKF, EKF and the
particle filter on

(a) ``linear12``: a 12-state linear-Gaussian model (six damped oscillators,
    T = 0.025 s, positions measured: m = 6, Q = R = 1e-3 I), with filterpy's
    ``UnscentedKalmanFilter`` (same sigma points, alpha = 1, beta = 2,
    kappa = 0) measured in the same run as the peer;
(a') ``linear12_m12``: the same model with the whole state measured,
    y = x + v (m = 12, the biped's measurement), filterpy again the peer;
(b) ``biped``: the biped's process model :class:`t2biped.dynamics.process.BipedProcess`
    (12 states, 6 torques, defaults) with the paper's y = x + v and
    Q = R = 1e-3 I. The truth follows a computed-torque loop around a bent
    pose; every filter sees the same torques and measurements.

(c) ``batched``: :class:`~t2biped.estimation.batch.BatchSRUKF` on the biped
    for B = 1, 10, 100 runs in lockstep: cost per run per step, against the
    "ABA floor" -- (2n + 1) x ``aba_calls_per_state`` ABA evaluations per run
    and step, priced at the measured per-state cost of one batched ABA call
    on B (2n + 1) states (the ratio shows what the filter adds to the model).

Method: every filter runs the same pre-simulated sequence; each step is
timed with ``perf_counter_ns``; a filter's figure is the median step over
``rounds`` round-robin passes (the minimum of the per-pass medians), which
keeps a busy shared machine from biasing one filter. The EKF uses analytic
Jacobians (the matrices on the linear model, Pinocchio's ABA derivatives
through the integrator on the biped). The PF has 200 particles. filterpy
is imported lazily (optional dependency); without it its entry is ``None``.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any, Callable

import numpy as np
import pinocchio
import pinocchio as pin
import scipy
from scipy.linalg import expm

from ..dynamics.process import BipedProcess, MeasurementModel
from .batch import BatchSRUKF
from .ekf import EKF
from .pf import ParticleFilter
from .srukf import SRUKF
from .ukf import UKF

# Imports inside functions are lazy on purpose: filterpy (the peer the benchmark compares with) is optional.

__all__ = ["run_benchmark", "format_report", "linear12_model"]

#: Sample time (s) of the linear benchmark model.
LINEAR_DT = 0.025
#: Noise level of both benchmarks (the paper's 1e-3 I).
NOISE = 1e-3


def linear12_model(m: int = 6) -> dict[str, Any]:
    """The 12-state benchmark model: six damped oscillators (position, rate),
    natural frequencies 1 ... 6 rad/s, damping ratio 0.05, exact ZOH
    discretization over T = 0.025 s; positions measured (``m = 6``) or the
    whole state, y = x + v like the biped (``m = 12``)."""

    if m not in (6, 12):
        raise ValueError(f"m must be 6 (positions) or 12 (the whole state), got {m!r}")
    n = 12
    Ac = np.zeros((n, n))
    for i in range(6):
        w = 1.0 + i
        Ac[2 * i, 2 * i + 1] = 1.0
        Ac[2 * i + 1, 2 * i] = -w * w
        Ac[2 * i + 1, 2 * i + 1] = -2 * 0.05 * w
    A = expm(Ac * LINEAR_DT)
    if m == 12:
        C = np.eye(n)
    else:
        C = np.zeros((m, n))
        C[np.arange(m), 2 * np.arange(m)] = 1.0
    return dict(A=A, C=C, Q=NOISE * np.eye(n), R=NOISE * np.eye(m), x0=np.tile([0.5, 0.0], 6),
                P0=0.01 * np.eye(n))


def _time_steps(step: Callable[[int], None], n_steps: int, warmup: int) -> tuple[np.ndarray, str | None]:
    """Per-step times (us) of ``step(warmup + k)``; stops at the first exception (a
    diverged filter), returning the steps timed so far and the error text."""
    out = np.empty(n_steps)
    clock = time.perf_counter_ns
    for i in range(warmup):
        try:
            step(i)
        except (ValueError, ArithmeticError) as exc:
            return np.empty(0), f"stopped in warm-up at step {i}: {exc}"
    for j in range(n_steps):
        t0 = clock()
        try:
            step(warmup + j)
        except (ValueError, ArithmeticError) as exc:
            return out[:j] / 1e3, f"stopped at step {warmup + j}: {exc}"
        out[j] = clock() - t0
    return out / 1e3, None


def _summarize(passes: list[np.ndarray], errors: list[str]) -> dict[str, Any]:
    done = [p for p in passes if p.size]
    res: dict[str, Any] = {"us_median": float("nan"), "us_mean": float("nan"), "us_min": float("nan"),
                           "us_p90": float("nan"), "steps": 0}
    if done:
        allt = np.concatenate(done)
        res = {"us_median": min(float(np.median(p)) for p in done), "us_mean": float(allt.mean()),
               "us_min": float(allt.min()), "us_p90": float(np.percentile(allt, 90)), "steps": int(allt.size)}
    if errors:
        res["error"] = errors[0]
    return res


def _round_robin(makers: dict[str, Callable[[], Callable[[int], None]]], n_steps: int, warmup: int,
                 rounds: int) -> dict[str, dict[str, Any]]:
    passes: dict[str, list[np.ndarray]] = {name: [] for name in makers}
    errors: dict[str, list[str]] = {name: [] for name in makers}
    for _ in range(rounds):
        for name, make in makers.items():
            times, err = _time_steps(make(), n_steps, warmup)
            passes[name].append(times)
            if err:
                errors[name].append(err)
    return {name: _summarize(passes[name], errors[name]) for name in makers}


def _bench_linear(repeats: int, seed: int, rounds: int, m: int = 6) -> dict[str, Any]:
    mdl = linear12_model(m)
    A, C, Q, R, x0, P0 = (mdl[k] for k in ("A", "C", "Q", "R", "x0", "P0"))
    n, m = A.shape[0], C.shape[0]
    warmup = 20
    steps = warmup + repeats
    rng = np.random.default_rng(seed)
    xt, ys = x0.copy(), np.empty((steps, m))
    for k in range(steps):
        xt = A @ xt + rng.multivariate_normal(np.zeros(n), Q)
        ys[k] = C @ xt + rng.multivariate_normal(np.zeros(m), R)
    At, Ct = np.ascontiguousarray(A.T), np.ascontiguousarray(C.T)

    def f(X: np.ndarray, u: Any) -> np.ndarray:
        return X @ At

    def h(X: np.ndarray) -> np.ndarray:
        return X @ Ct

    def ours(factory: Callable[[], Any]) -> Callable[[], Callable[[int], None]]:
        def make() -> Callable[[int], None]:
            flt = factory()

            def step(k: int) -> None:
                flt.predict()
                flt.update(ys[k])
            return step
        return make

    makers: dict[str, Callable[[], Callable[[int], None]]] = {
        "SRUKF": ours(lambda: SRUKF(f, h, Q, R, x0, P0)),
        "SRUKF (literal cholupdate)": ours(lambda: SRUKF(f, h, Q, R, x0, P0, w0_in_qr=False)),
        "UKF": ours(lambda: UKF(f, h, Q, R, x0, P0)),
        "EKF": ours(lambda: EKF(f, h, Q, R, x0, P0, F_jac=lambda x, u: A, H_jac=lambda x: C)),
        "PF": ours(lambda: ParticleFilter(f, h, Q, R, x0, P0, n_particles=200, seed=seed)),
    }
    filterpy_note = None
    agreement = None
    try:
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
    except ImportError as exc:  # optional dependency
        filterpy_note = f"filterpy not available: {exc}"
    else:
        def make_fp() -> Any:
            pts = MerweScaledSigmaPoints(n, alpha=1.0, beta=2.0, kappa=0.0)
            ukf = UnscentedKalmanFilter(n, m, LINEAR_DT, hx=lambda x: C @ x, fx=lambda x, dt: A @ x,
                                        points=pts)
            ukf.x, ukf.P, ukf.Q, ukf.R = x0.copy(), P0.copy(), Q.copy(), R.copy()
            return ukf

        def fp_maker() -> Callable[[int], None]:
            ukf = make_fp()

            def step(k: int) -> None:
                ukf.predict()
                ukf.update(ys[k])
            return step
        makers["filterpy UKF"] = fp_maker
        # Same algorithm? Compare filterpy's UKF with ours over the whole sequence.
        fp, ukf, sr = make_fp(), UKF(f, h, Q, R, x0, P0), SRUKF(f, h, Q, R, x0, P0)
        dx = 0.0
        for y in ys:
            fp.predict(), ukf.predict(), sr.predict()
            fp.update(y), ukf.update(y), sr.update(y)
            dx = max(dx, float(np.abs(fp.x - ukf.x).max()), float(np.abs(sr.x - ukf.x).max()))
        agreement = {"max_abs_dx_filterpy_SRUKF_UKF": dx}
    timings = _round_robin(makers, repeats, warmup, rounds)
    out: dict[str, Any] = {"n": n, "m": m, "filters": timings, "agreement": agreement}
    if filterpy_note:
        out["filterpy_note"] = filterpy_note
    return out


def _bench_biped(repeats: int, seed: int, rounds: int) -> dict[str, Any]:


    proc = BipedProcess()
    meas = MeasurementModel(dim_x=proc.nx)
    model, data = proc.model, proc.model.createData()
    n, nv = proc.nx, proc.nv
    q_ref = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2])
    Q, R = NOISE * np.eye(n), NOISE * np.eye(n)
    x0, P0 = np.concatenate([q_ref, np.zeros(nv)]), NOISE * np.eye(n)
    warmup = 3
    steps = warmup + repeats
    rng = np.random.default_rng(seed)
    taus, ys = _biped_truth(proc, x0, q_ref, Q, R, steps, rng)

    def ours(factory: Callable[[], Any]) -> Callable[[], Callable[[int], None]]:
        def make() -> Callable[[int], None]:
            flt = factory()

            def step(k: int) -> None:
                flt.predict(taus[k])
                flt.update(ys[k])
            return step
        return make

    makers = {
        "SRUKF": ours(lambda: SRUKF(proc, meas, Q, R, x0, P0)),
        "UKF": ours(lambda: UKF(proc, meas, Q, R, x0, P0)),
        "EKF": ours(lambda: EKF(proc, meas, Q, R, x0, P0, F_jac=proc.state_jacobian, H_jac=meas.jacobian)),
        "PF": ours(lambda: ParticleFilter(proc, meas, Q, R, x0, P0, n_particles=200, seed=seed)),
    }
    # The PF costs ~8x the SRUKF's model evaluations per step; with 200 particles in 12
    # dimensions and R = 1e-3 I its effective sample size is ~1 and it loses track within
    # ~20 samples (then its open-loop particles diverge): time its first steps only.
    pf_steps = max(3, min(repeats, 12))
    timings = _round_robin({k: v for k, v in makers.items() if k != "PF"}, repeats, warmup, rounds)
    timings.update(_round_robin({"PF": makers["PF"]}, pf_steps, warmup, 1))

    # Cost anatomy: one pin.aba, one batched ABA per state, one process-model call on 2n+1 states.
    X = np.tile(x0, (2 * n + 1, 1)) + 1e-3 * rng.standard_normal((2 * n + 1, n))
    tau0 = taus[0]
    aba_us = _per_call_us(lambda: pin.aba(model, data, x0[:nv], x0[nv:], tau0), 2000)
    batch_us = _per_call_us(lambda: proc.acceleration(X[:, :nv], X[:, nv:], tau0), 300) / X.shape[0]
    f_us = _per_call_us(lambda: proc(X, tau0), 50)
    return {"n": n, "m": n, "process": repr(proc), "filters": timings,
            "cost": {"pin_aba_us": aba_us, "batched_aba_us_per_state": batch_us,
                     "process_call_us_2n+1_states": f_us,
                     "aba_per_state_per_step": proc.aba_calls_per_state}}


def _biped_truth(proc: Any, x0: np.ndarray, q_ref: np.ndarray, Q: np.ndarray, R: np.ndarray, steps: int,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Torques and measurements y = x + v of a computed-torque loop around ``q_ref``."""

    model, data, nv, n = proc.model, proc.model.createData(), proc.nv, proc.nx
    kp, kd = 25.0, 10.0  # computed-torque gains of the truth's loop (1/s^2, 1/s)
    xt, taus, ys = x0.copy(), np.empty((steps, nv)), np.empty((steps, n))
    for k in range(steps):
        q, v = xt[:nv], xt[nv:]
        taus[k] = pin.rnea(model, data, q, v, kp * (q_ref - q) - kd * v)
        xt = proc(xt, taus[k]) + rng.multivariate_normal(np.zeros(n), Q)
        ys[k] = xt + rng.multivariate_normal(np.zeros(n), R)
    return taus, ys


#: Batch sizes of the batched-SRUKF benchmark.
BATCH_SIZES = (1, 10, 100)


def _bench_batched(repeats: int, seed: int, rounds: int, batch_sizes: tuple[int, ...]) -> dict[str, Any]:
    """Per-run step cost of :class:`~.batch.BatchSRUKF` on the biped, and the ABA floor.

    For each B: B runs (x0 and measurements perturbed per run) step in
    lockstep; the per-run cost is the median step / B. The floor is the
    ABA work the step cannot avoid, B (2n+1) states x ``aba_calls_per_state``
    ABA evaluations, priced at the cost per state of one batched ABA call
    on B (2n+1) states (``BipedProcess.acceleration``), measured in the same
    round as the filter. Steps per pass: min(repeats, max(5, 2000 // B)).
    """
    from ..dynamics.process import BipedProcess

    proc = BipedProcess()
    n, nv = proc.nx, proc.nv
    q_ref = np.array([0.1, -0.3, 0.2, -0.3, 0.5, -0.2])
    Q, R = NOISE * np.eye(n), NOISE * np.eye(n)
    x0, P0 = np.concatenate([q_ref, np.zeros(nv)]), NOISE * np.eye(n)
    warmup = 2
    n_steps = {B: min(repeats, max(5, 2000 // B)) for B in batch_sizes}
    rng = np.random.default_rng(seed)
    taus, ys = _biped_truth(proc, x0, q_ref, Q, R, warmup + max(n_steps.values()), rng)
    pts = 2 * n + 1
    out: dict[str, Any] = {"n": n, "m": n, "sigma_points": pts, "aba_per_state": proc.aba_calls_per_state,
                           "sizes": {}}
    for B in batch_sizes:
        x0s = x0 + 0.01 * rng.standard_normal((B, n))
        dy = 0.01 * rng.standard_normal((B, n))
        U = np.repeat(taus[:, None, :], B, axis=1)
        Xs = np.repeat(x0s, pts, axis=0) + 1e-3 * rng.standard_normal((B * pts, n))
        q, v, tau = np.ascontiguousarray(Xs[:, :nv]), np.ascontiguousarray(Xs[:, nv:]), np.repeat(taus[:1], B * pts, 0)
        step_med, floor_med = [], []
        err = None
        for _ in range(rounds):
            flt = BatchSRUKF(proc, _identity, Q, R, x0s, P0)

            def step(k: int) -> None:
                flt.predict(U[k])
                flt.update(ys[k] + dy)
            times, err = _time_steps(step, n_steps[B], warmup)
            if times.size:
                step_med.append(float(np.median(times)) / B)
            aba_calls = 3
            t = [_per_call_us(lambda: proc.acceleration(q, v, tau), 1) for _ in range(aba_calls)]
            floor_med.append(min(t) / (B * pts) * pts * proc.aba_calls_per_state)
        per_run = min(step_med) if step_med else float("nan")
        floor = min(floor_med)
        out["sizes"][B] = {"us_per_run_step": per_run, "aba_floor_us_per_run_step": floor,
                           "ratio_to_floor": per_run / floor, "steps": n_steps[B], "error": err}
    return out


def _identity(X: np.ndarray) -> np.ndarray:
    return X


def _per_call_us(fn: Callable[[], Any], n: int) -> float:
    fn()
    t0 = time.perf_counter_ns()
    for _ in range(n):
        fn()
    return (time.perf_counter_ns() - t0) / n / 1e3


def run_benchmark(repeats: int = 200, seed: int = 0, rounds: int = 3,
                  batch_sizes: tuple[int, ...] = BATCH_SIZES) -> dict[str, Any]:
    """Time every filter on both benchmarks; see the module docstring.

    Parameters
    ----------
    repeats : int
        Timed predict + update steps per filter and pass (the biped PF uses
        at most 12, after 3 warm-up steps).
    seed : int
        Seed of the simulated truth, the noise and the PF.
    rounds : int
        Round-robin passes; each filter's figure is its best per-pass median.
    batch_sizes : tuple of int
        B of the batched-SRUKF section (default 1, 10, 100).

    Returns
    -------
    dict
        ``{"meta", "linear12", "linear12_m12", "biped", "batched", "ratios",
        "targets"}``; times in microseconds per predict + update.
    """
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    if int(rounds) != rounds or rounds < 1:
        raise ValueError(f"rounds must be a positive integer, got {rounds!r}")
    repeats, rounds = int(repeats), int(rounds)


    lin = _bench_linear(repeats, seed, rounds)
    lin12 = _bench_linear(repeats, seed, rounds, m=12)
    bip = _bench_biped(repeats, seed, rounds)
    bat = _bench_batched(repeats, seed, rounds, tuple(batch_sizes))
    lf, bf, lf12 = lin["filters"], bip["filters"], lin12["filters"]
    ratios: dict[str, float | None] = {
        "linear12 filterpy UKF / SRUKF": (lf["filterpy UKF"]["us_median"] / lf["SRUKF"]["us_median"]
                                          if "filterpy UKF" in lf else None),
        "linear12 m=12 filterpy UKF / SRUKF": (lf12["filterpy UKF"]["us_median"] / lf12["SRUKF"]["us_median"]
                                               if "filterpy UKF" in lf12 else None),
        "linear12 UKF / SRUKF": lf["UKF"]["us_median"] / lf["SRUKF"]["us_median"],
        "linear12 UKF / SRUKF (literal cholupdate)":
            lf["UKF"]["us_median"] / lf["SRUKF (literal cholupdate)"]["us_median"],
        "biped UKF / SRUKF": bf["UKF"]["us_median"] / bf["SRUKF"]["us_median"],
    }
    for B, r in bat["sizes"].items():
        ratios[f"batched SRUKF per run / ABA floor, B = {B}"] = r["ratio_to_floor"]
    fp_ratio = ratios["linear12 filterpy UKF / SRUKF"]
    fp12 = ratios["linear12 m=12 filterpy UKF / SRUKF"]
    big = max(bat["sizes"]) if bat["sizes"] else None
    targets = {
        "SRUKF >= 5x faster than filterpy UKF (linear12)": None if fp_ratio is None else fp_ratio >= 5.0,
        "SRUKF >= 5x faster than filterpy UKF (linear12, m = 12)": None if fp12 is None else fp12 >= 5.0,
        f"batched SRUKF per run <= 1.5x ABA floor (B = {big})":
            None if big is None else bat["sizes"][big]["ratio_to_floor"] <= 1.5,
        "SRUKF step on the biped < 1 ms": bf["SRUKF"]["us_median"] < 1000.0,
        "SRUKF no slower than UKF (linear12)": ratios["linear12 UKF / SRUKF"] >= 1.0,
        "SRUKF no slower than UKF (biped)": ratios["biped UKF / SRUKF"] >= 1.0,
    }
    try:
        import filterpy
        fp_version = filterpy.__version__
    except ImportError:
        fp_version = None

    meta = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "pinocchio": pinocchio.__version__, "filterpy": fp_version, "machine": platform.machine(),
            "cpus": os.cpu_count(), "repeats": repeats, "rounds": rounds, "seed": seed}
    return {"meta": meta, "linear12": lin, "linear12_m12": lin12, "biped": bip, "batched": bat,
            "ratios": ratios, "targets": targets}


def format_report(result: dict[str, Any]) -> str:
    """Human-readable table of :func:`run_benchmark`'s result."""
    meta = result["meta"]
    lines = [
        "Estimator benchmark: microseconds per predict + update (median; mean, p90)",
        f"  python {meta['python']}, numpy {meta['numpy']}, scipy {meta['scipy']}, "
        f"pinocchio {meta['pinocchio']}, filterpy {meta['filterpy']}, {meta['cpus']} CPUs; "
        f"{meta['repeats']} steps x {meta['rounds']} rounds, seed {meta['seed']}",
    ]
    for key, title in (("linear12", "(a) 12-state linear-Gaussian model, m = 6"),
                       ("linear12_m12", "(a') the same model, y = x + v (m = 12, the biped's measurement)"),
                       ("biped", "(b) biped process model (12 states), y = x + v")):
        sec = result[key]
        lines.append("")
        lines.append(title)
        for name, t in sec["filters"].items():
            lines.append(f"  {name:<28s} {t['us_median']:10.1f} us   ({t['us_mean']:.1f}, {t['us_p90']:.1f};"
                         f" {t['steps']} steps)")
            if t.get("error"):
                lines.append(f"    ! {t['error']}")
        if sec.get("filterpy_note"):
            lines.append(f"  ({sec['filterpy_note']})")
        if sec.get("agreement"):
            lines.append(f"  max |x| difference filterpy UKF vs our UKF vs SRUKF over the run: "
                         f"{sec['agreement']['max_abs_dx_filterpy_SRUKF_UKF']:.1e}")
        if "cost" in sec:
            c = sec["cost"]
            lines.append(f"  {sec['process']}")
            lines.append(f"  cost: pin.aba {c['pin_aba_us']:.2f} us/call; batched ABA "
                         f"{c['batched_aba_us_per_state']:.2f} us/state; f on 2n+1 = 25 states "
                         f"{c['process_call_us_2n+1_states']:.0f} us "
                         f"({c['aba_per_state_per_step']} ABA per state)")
    bat = result.get("batched")
    if bat:
        lines.append("")
        lines.append(f"(c) BatchSRUKF on the biped, B runs in lockstep: us per run per predict + update; "
                     f"ABA floor = {bat['sigma_points']} states x {bat['aba_per_state']} ABA x (batched ABA "
                     "us/state)")
        for B, r in bat["sizes"].items():
            lines.append(f"  B = {B:<4d} {r['us_per_run_step']:9.1f} us/run   floor {r['aba_floor_us_per_run_step']:7.1f}"
                         f" us   ratio {r['ratio_to_floor']:.2f}   ({r['steps']} steps)")
            if r.get("error"):
                lines.append(f"    ! {r['error']}")
    lines.append("")
    lines.append("Ratios (> 1: SRUKF faster; batched: cost / floor)")
    for name, r in result["ratios"].items():
        lines.append(f"  {name:<44s} {'n/a' if r is None else f'{r:.2f}'}")
    lines.append("Targets")
    for name, ok in result["targets"].items():
        lines.append(f"  [{'n/a' if ok is None else ('met' if ok else 'MISSED')}] {name}")
    return "\n".join(lines)
