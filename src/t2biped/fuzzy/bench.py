"""Benchmark of the trunk controller against pyit2fls, measured in one run.

What is measured (``run_benchmark``):

* our :class:`~t2biped.fuzzy.system.T2FLC` on the ``paper`` preset (35
  rules): time per single inference (scalar Python floats, distinct random
  inputs, best of ``repeats`` passes) and per input of one batched call on
  ``n_batch`` inputs; the same for the :class:`T1FLC`;
* pyit2fls's ``IT2Mamdani`` (product t-norm, max s-norm, centre-of-sets,
  KM) built from the *same* preset: time per ``evaluate`` call, and the
  ratio to ours.  pyit2fls needs a discretized output universe to compute
  the consequent centroids (which it does again on every call); we give
  it ``pyit2fls_domain_points`` points over the preset's output universe
  (201: 0.6 mm steps, about 9 ms per call; the cost grows with the points);
* correctness of pyit2fls's type reducers ``KM_algorithm`` and
  ``EKM_algorithm`` fed exactly our firing intervals and our consequent
  centroids for ``n_compare`` random inputs: the number of inputs where
  either end point differs from our exact result by more than ``1e-9``.

pyit2fls is an optional dependency (``pip install t2biped[bench]``); it is
imported lazily here and a clear error is raised when it is missing.
Targets (from the issue, checked by this benchmark, not by timed tests):
single inference < 25 us, batched < 2 us per input, >= 300x pyit2fls.
"""

from __future__ import annotations

import gc
import signal
import threading
import time
from typing import Any, Callable

import numpy as np

from t2biped.fuzzy.preset import FuzzyPreset
from t2biped.fuzzy.t1flc import T1FLC
from t2biped.fuzzy.t2flc import T2FLC
from t2biped.fuzzy.type_reduction import km_cos

# Imports inside functions are lazy on purpose: pyit2fls (the peer the benchmark compares with) is optional.

__all__ = ["run_benchmark", "format_report", "TARGETS"]

TARGETS: dict[str, float] = {
    "t2flc_single_us": 25.0,
    "t2flc_batch_us_per_input": 2.0,
    "speedup_single": 300.0,
}
"""Targets of the issue: upper bounds on times (us), lower bound on the ratio."""

TOLERANCE: float = 1.0e-9
"""A type-reduction result 'disagrees' when an end point is off by more (metres)."""


def _import_pyit2fls():
    try:
        import pyit2fls  # noqa: F401  (heavy: pulls in matplotlib)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the fuzzy benchmark compares against pyit2fls, which is not installed; "
            "install it with `pip install pyit2fls` (or `pip install t2biped[bench]`)"
        ) from exc
    try:
        from importlib.metadata import version

        ver = version("pyit2fls")
    except Exception:  # pragma: no cover - metadata missing
        ver = "unknown"
    return pyit2fls, ver


def _best_time(fn: Callable[[], Any], repeats: int) -> float:
    """Best wall time of ``repeats`` calls of ``fn`` (seconds), GC paused."""
    best = float("inf")
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
    finally:
        if gc_was:
            gc.enable()
    return best


class _Timeout(Exception):
    pass


def _with_timeout(fn: Callable[[], Any], seconds: float) -> Any:
    """Call ``fn``; give up after ``seconds`` where a timer signal is available.

    pyit2fls's EKM loops ``while True`` without an iteration cap; a
    non-terminating case must not hang the benchmark.  Off the main thread
    or without ``setitimer`` (Windows) the call simply runs unguarded.
    """
    if not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        return fn()

    def _raise(signum, frame):  # pragma: no cover - only on a hang
        raise _Timeout()

    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return fn()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def _build_pyit2fls(p, preset: FuzzyPreset, domain_points: int, span_sigmas: float):
    """The preset as a pyit2fls IT2Mamdani (CoSet, KM, product t-norm)."""
    sys_ = p.IT2Mamdani(p.product_t_norm, p.max_s_norm, method="CoSet", algorithm="KM")
    sys_.add_input_variable("hip")
    sys_.add_input_variable("ankle")
    sys_.add_output_variable("trunk")

    def sets(var, bounds, n):
        dom = np.linspace(bounds[0], bounds[1], n)
        # pyit2fls parametrizes the uncertain mean by centre and spread m2 - m1.
        return {
            lab: p.IT2FS_Gaussian_UncertMean(dom, [0.5 * (m1 + m2), m2 - m1, var.sigma, 1.0])
            for lab, m1, m2 in var.sets
        }

    hip = sets(preset.hip, preset.hip.universe, 101)  # input domains: plotting only
    ankle = sets(preset.ankle, preset.ankle.universe, 101)
    # The output domain must hold the whole consequent sets: pyit2fls
    # computes centroids on it, and a domain cut at the preset's universe
    # would truncate the edge sets (ES, EB) and shift their centroids by
    # millimetres.  Our centroids are over the real line.
    tr = preset.trunk
    lo = min(m1 for _, m1, _ in tr.sets) - span_sigmas * tr.sigma
    hi = max(m2 for _, _, m2 in tr.sets) + span_sigmas * tr.sigma
    trunk = sets(tr, (lo, hi), domain_points)
    for h, a, t in preset.rule_list():
        sys_.add_rule([("hip", hip[h]), ("ankle", ankle[a])], [("trunk", trunk[t])])
    return sys_


def run_benchmark(
    n_batch: int = 10000,
    n_compare: int = 200,
    seed: int = 0,
    *,
    n_single: int = 5000,
    n_pyit2fls: int = 20,
    pyit2fls_domain_points: int = 201,
    pyit2fls_span_sigmas: float = 5.0,
    repeats: int = 5,
    preset: str = "paper",
) -> dict[str, Any]:
    """Time our controllers and pyit2fls on one preset, and check pyit2fls's KM/EKM.

    Parameters
    ----------
    n_batch:
        Inputs of the batched timing.
    n_compare:
        Random inputs on which pyit2fls's ``KM_algorithm`` and
        ``EKM_algorithm`` are compared with our exact type reduction.
    seed:
        Seed of the ``numpy.random.Generator`` drawing every input
        (uniform over the preset's universes).
    n_single, n_pyit2fls, repeats:
        Calls per single-inference timing pass (ours, pyit2fls) and passes
        (best kept) for our timings.
    pyit2fls_domain_points, pyit2fls_span_sigmas:
        pyit2fls's discretized output universe: that many points over
        ``[min m1 - span*sigma, max m2 + span*sigma]`` of the output sets.
    preset:
        Preset name or path.

    Returns
    -------
    dict
        Times in microseconds, the speed-up ratio, the disagreement counts
        and largest errors, and ``meets_targets`` (see :data:`TARGETS`).
    """
    p, p_version = _import_pyit2fls()
    rng = np.random.default_rng(seed)
    t2 = T2FLC.from_preset(preset)
    t1 = T1FLC.from_preset(preset)
    pr = t2.preset

    def draw(n: int) -> tuple[np.ndarray, np.ndarray]:
        return rng.uniform(*pr.hip.universe, n), rng.uniform(*pr.ankle.universe, n)

    # The inputs are drawn in this order (single, batch, pyit2fls, compare): same seed, same inputs.
    ours = _time_ours(t2, t1, draw(n_single), draw(n_batch), repeats)
    psys = _build_pyit2fls(p, pr, pyit2fls_domain_points, pyit2fls_span_sigmas)
    p_single, p_diff = _time_pyit2fls(psys, t2, draw(n_pyit2fls))
    reducers = _compare_reducers(p, t2, draw(n_compare))

    t2_single, t2_batch = ours["t2flc_single_us"], ours["t2flc_batch_us_per_input"]
    speedup = p_single / t2_single
    result: dict[str, Any] = {
        "preset": pr.name,
        "n_rules": t2.n_rules,
        "seed": seed,
        "n_single": n_single,
        "n_batch": n_batch,
        **ours,
        "pyit2fls_version": p_version,
        "pyit2fls_domain_points": pyit2fls_domain_points,
        "pyit2fls_span_sigmas": pyit2fls_span_sigmas,
        "pyit2fls_n_calls": n_pyit2fls,
        "pyit2fls_single_us": p_single,
        "speedup_single": speedup,
        "speedup_vs_batched": p_single / t2_batch,
        "pyit2fls_output_max_abs_diff": p_diff,
        "n_compare": n_compare,
        "tolerance": TOLERANCE,
        **reducers,
    }
    result["meets_targets"] = {
        "t2flc_single_us": t2_single < TARGETS["t2flc_single_us"],
        "t2flc_batch_us_per_input": t2_batch < TARGETS["t2flc_batch_us_per_input"],
        "speedup_single": speedup >= TARGETS["speedup_single"],
    }
    return result


def _time_ours(t2: T2FLC, t1: T1FLC, single_inputs: tuple[np.ndarray, np.ndarray],
               batch_inputs: tuple[np.ndarray, np.ndarray], repeats: int) -> dict[str, float]:
    """Our controllers' times (us): one inference on Python floats, and per input of one batched call."""
    sh, sa = single_inputs
    pairs = list(zip(sh.tolist(), sa.tolist()))

    def single(flc) -> Callable[[], None]:
        def run() -> None:
            for h, a in pairs:
                flc(h, a)

        return run

    bh, ba = batch_inputs
    t2_single = _best_time(single(t2), repeats) / len(pairs) * 1e6
    t1_single = _best_time(single(t1), repeats) / len(pairs) * 1e6
    t2_batch = _best_time(lambda: t2(bh, ba), repeats) / len(bh) * 1e6
    t1_batch = _best_time(lambda: t1(bh, ba), repeats) / len(bh) * 1e6
    return {"t2flc_single_us": t2_single, "t2flc_batch_us_per_input": t2_batch,
            "t1flc_single_us": t1_single, "t1flc_batch_us_per_input": t1_batch}


def _time_pyit2fls(psys, t2: T2FLC, inputs: tuple[np.ndarray, np.ndarray]) -> tuple[float, float]:
    """pyit2fls's time per inference (us, garbage collector off) of the same 35-rule system, and its
    largest |crisp output - ours| on those inputs."""
    ph, pa = inputs
    n = len(ph)
    p_out = np.empty(n)
    gc_was = gc.isenabled()
    gc.disable()
    try:
        t0 = time.perf_counter()
        for i in range(n):
            tr = psys.evaluate({"hip": float(ph[i]), "ankle": float(pa[i])})["trunk"]
            p_out[i] = 0.5 * (tr[0] + tr[1])
        p_single = (time.perf_counter() - t0) / n * 1e6
    finally:
        if gc_was:
            gc.enable()
    ours = np.asarray(t2(ph, pa))
    return p_single, float(np.max(np.abs(p_out - ours)))


def _compare_reducers(p, t2: T2FLC, inputs: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
    """pyit2fls's KM_algorithm and EKM_algorithm on our firing intervals and rule centroids, against
    our exact type reduction: disagreements beyond :data:`TOLERANCE`, largest errors, hangs, EKM's worst."""
    ch, ca = inputs
    fl, fu = t2.firing(ch, ca)
    cl, cr = t2.rule_centroids
    yl, yr = km_cos(fl, fu, cl, cr, method="exact")
    out: dict[str, Any] = {}
    worst: dict[str, dict[str, Any]] = {}
    for name, fn in (("km", p.KM_algorithm), ("ekm", p.EKM_algorithm)):
        out[f"{name}_disagreements"], out[f"{name}_max_abs_error"], out[f"{name}_hangs"], worst[name] = \
            _compare_reducer(fn, ch, ca, fl, fu, cl, cr, yl, yr)
    keys = ("km_disagreements", "ekm_disagreements", "km_max_abs_error", "ekm_max_abs_error", "km_hangs",
            "ekm_hangs")
    return {**{k: out[k] for k in keys}, "ekm_worst_case": worst["ekm"]}


def _compare_reducer(fn, ch, ca, fl, fu, cl, cr, yl, yr) -> tuple[int, float, int, dict[str, Any]]:
    """One pyit2fls reducer on every input: (disagreements, largest error, hangs, the worst input)."""
    bad = 0
    hung = 0
    emax = 0.0
    wex: dict[str, Any] = {}
    for i in range(len(ch)):
        iv = np.column_stack((cl, cr, fl[i], fu[i]))
        try:
            ql, qr = _with_timeout(lambda: fn(iv.copy(), []), 5.0)
            err = max(abs(float(ql) - yl[i]), abs(float(qr) - yr[i]))
        except _Timeout:  # pragma: no cover - only on a hang
            hung += 1
            err = float("inf")
            ql = qr = float("nan")
        if not err <= TOLERANCE:
            bad += 1
        if err > emax or not wex:
            emax = max(emax, err)
            wex = {
                "y_hip": float(ch[i]),
                "y_ankle": float(ca[i]),
                "pyit2fls": (float(ql), float(qr)),
                "exact": (float(yl[i]), float(yr[i])),
            }
    return bad, emax, hung, wex


def format_report(result: dict[str, Any]) -> str:
    """Human-readable report of :func:`run_benchmark`'s result."""
    r = result
    ok = r.get("meets_targets", {})

    def mark(key: str) -> str:
        return "ok" if ok.get(key) else "MISSED"

    lines = [
        f"t2biped fuzzy benchmark: preset '{r['preset']}', {r['n_rules']} rules, seed {r['seed']}",
        f"  T2FLC single inference      {r['t2flc_single_us']:10.2f} us        "
        f"(target < {TARGETS['t2flc_single_us']:g} us: {mark('t2flc_single_us')})",
        f"  T2FLC batched ({r['n_batch']} inputs) {r['t2flc_batch_us_per_input']:8.3f} us/input  "
        f"(target < {TARGETS['t2flc_batch_us_per_input']:g} us: {mark('t2flc_batch_us_per_input')})",
        f"  T1FLC single / batched      {r['t1flc_single_us']:10.2f} us / {r['t1flc_batch_us_per_input']:.3f} us/input",
        f"  pyit2fls {r['pyit2fls_version']} IT2Mamdani (CoSet, KM, {r['pyit2fls_domain_points']}-point "
        f"output domain): {r['pyit2fls_single_us']:.0f} us per inference ({r['pyit2fls_n_calls']} calls)",
        f"  speed-up, single inference  {r['speedup_single']:10.0f}x          "
        f"(target >= {TARGETS['speedup_single']:g}x: {mark('speedup_single')})",
        f"  speed-up vs our batched     {r['speedup_vs_batched']:10.0f}x",
        f"  pyit2fls crisp output vs ours: max |diff| {r['pyit2fls_output_max_abs_diff']:.2e} "
        "(its centroids come from the discretized domain)",
        f"  pyit2fls type reducers fed our firing intervals and centroids, {r['n_compare']} inputs, "
        f"tolerance {r['tolerance']:g}:",
        f"    KM_algorithm  disagrees on {r['km_disagreements']:4d} / {r['n_compare']}  "
        f"(max error {r['km_max_abs_error']:.2e})",
        f"    EKM_algorithm disagrees on {r['ekm_disagreements']:4d} / {r['n_compare']}  "
        f"(max error {r['ekm_max_abs_error']:.2e})",
    ]
    if r.get("km_hangs") or r.get("ekm_hangs"):
        lines.append(f"    did not terminate within 5 s: KM {r['km_hangs']}, EKM {r['ekm_hangs']}")
    w = r.get("ekm_worst_case") or {}
    if w and r.get("ekm_disagreements"):
        lines.append(
            f"    EKM worst case: y_hip={w['y_hip']:.6f}, y_ankle={w['y_ankle']:.6f}: "
            f"pyit2fls [{w['pyit2fls'][0]:.9f}, {w['pyit2fls'][1]:.9f}] vs exact "
            f"[{w['exact'][0]:.9f}, {w['exact'][1]:.9f}]"
        )
    return "\n".join(lines)
