r"""Integrators chosen by measured accuracy: the error of one sample's flow.

For each candidate (explicit Runge-Kutta tableau x equal substeps over the
sample time T), the map :math:`x(k) \mapsto x(k+1)` with the torque held is
compared with SciPy's DOP853 at rtol 1e-11, atol 1e-12 on Pinocchio's ABA,
on **states from real runs**: every sample of closed-loop records (the
calibrated and paper T2FLC + SRUKF under each noise reading, paper noise)
with the torque that run applied, and the SRUKF's sigma points about them
(the states the filter's process model sees: the state +/- the columns of
sqrt(n P), P the paper's Q + R). The bars (issue 15): the plant's flow
within 1e-8 rad per sample, the filters' within 1e-6 rad.

:func:`measure` returns one row per candidate; :func:`choose` the cheapest
one under a bar. ``t2biped bench integrators`` prints the table, and
``tests/test_integration_accuracy.py`` checks that the defaults of
:class:`t2biped.sim.SimConfig` are the cheapest DP5 choices meeting the bars.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from ..robot.model import stance_model
from ..sim import SimConfig, simulate_many
from .process import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, BipedProcess

__all__ = ["IntegratorError", "sample_states", "measure", "choose", "PLANT_BAR", "FILTER_BAR",
           "run_benchmark", "format_report", "CANDIDATES", "BAR_MARGIN", "WideRow", "measure_wide", "WIDE_SEEDS"]

#: Largest per-sample joint-angle error of the true plant's integrator (rad).
PLANT_BAR = 1e-8
#: Largest per-sample joint-angle error of the estimators' process model (rad).
FILTER_BAR = 1e-6
#: (integrator, substeps) candidates, cheapest first within each method.
#: RK6 x 1 (7 ABA evaluations) is the one candidate between DP5 x 1 (6) and DP5 x 2 (12) with an
#: order above 5: cheaper than the filters' default if it passed their bar (issue 24).
#: Tsitouras' tsit5 x 1 (6) is the other: within the filters' bar, not with the default's margin.
CANDIDATES: tuple[tuple[str, int], ...] = (
    ("rk4", 1), ("rk4", 2), ("rk4", 4), ("dp5", 1), ("dp5", 2), ("dp5", 3), ("dp5", 4), ("dp5", 5),
    ("dp5", 10), ("rk6", 1), ("rk6", 2), ("tsit5", 1), ("tsit5", 2))
#: The share of its bar an integrator may use to be chosen as a default: errors measured on a sample of
#: states must leave room for the states it did not hold (tests/test_integration_accuracy.py asks it).
BAR_MARGIN = 2.0


@dataclass(frozen=True)
class IntegratorError:
    integrator: str
    substeps: int
    aba_calls: int
    """ABA evaluations per state per sample."""
    max_angle_error: float
    """Worst joint-angle error over the states (rad)."""
    max_rate_error: float
    """Worst joint-rate error (rad/s)."""
    n_states: int


def sample_states(seeds: Sequence[int] = (0, 1), every: int = 4, sigma_points: bool = True,
                  readings: Sequence[str] = ("model", "state", "torque")) -> tuple[np.ndarray, np.ndarray]:
    """States and held torques (N, 12), (N, 6) from closed-loop runs (see module doc)."""

    X, U = [], []
    for reading in readings:
        for preset in ("calibrated", "paper"):
            config = SimConfig(preset=preset, process_noise_on=reading)
            for rec in simulate_many(config, list(seeds)):
                tau = rec["tau"] + rec["tau_disturbance"]
                for k in range(0, rec.n_samples - 1, every):
                    X.append(rec["x_true"][k])
                    U.append(tau[k])
    X, U = np.array(X), np.array(U)
    if sigma_points:
        spread = np.sqrt(12 * 2e-3)  # sqrt(n (Q + R)) with the paper's 1e-3 each
        offsets = np.concatenate([np.eye(12), -np.eye(12)]) * spread
        X = np.concatenate([X] + [X[::8] + d for d in offsets[::3]])
        U = np.concatenate([U] + [U[::8]] * len(offsets[::3]))
    return X, U


def _reference(model: pin.Model, X: np.ndarray, U: np.ndarray, dt: float) -> np.ndarray:

    data = model.createData()
    out = np.empty_like(X)
    for i, (x, u) in enumerate(zip(X, U)):
        def rhs(_, s, u=u):
            return np.concatenate([s[6:], pin.aba(model, data, s[:6], s[6:], u)])

        out[i] = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    return out


def measure(X: np.ndarray | None = None, U: np.ndarray | None = None, dt: float = 0.025,
            candidates: Sequence[tuple[str, int]] = CANDIDATES) -> list[IntegratorError]:
    """Per-sample error of each candidate against DOP853 on the states X with torques U."""

    if X is None or U is None:
        X, U = sample_states()
    model = stance_model()
    ref = _reference(model, X, U, dt)
    rows = []
    for integrator, substeps in candidates:
        f = BipedProcess(model, dt=dt, substeps=substeps, integrator=integrator)
        err = np.abs(f(X, U) - ref)
        rows.append(IntegratorError(integrator, substeps, f.aba_calls_per_state, float(err[:, :6].max()),
                                    float(err[:, 6:].max()), len(X)))
    return rows


def choose(rows: Sequence[IntegratorError], bar: float, integrator: str | None = "dp5") -> IntegratorError:
    """The cheapest candidate of ``integrator`` (None: of any method) whose angle error is within ``bar``."""
    ok = [r for r in rows if integrator in (None, r.integrator) and r.max_angle_error <= bar]
    if not ok:
        raise ValueError(f"no {integrator} candidate meets {bar:g} rad")
    return min(ok, key=lambda r: r.aba_calls)


#: Seeds of the wider sample (:func:`measure_wide`): every sample of these runs, not every 4th of two.
WIDE_SEEDS: tuple[int, ...] = tuple(range(6))


@dataclass(frozen=True)
class WideRow:
    """One integrator's per-sample angle error over one reading's states of the wider sample."""

    reading: str
    integrator: str
    substeps: int
    bar: float
    n_states: int
    max_angle_error: float
    p99_angle_error: float
    n_over_bar: int
    """States whose error exceeds ``bar``."""
    max_rate_at_worst: float
    """Largest joint rate |qd| (rad/s) of the worst state."""


def measure_wide(seeds: Sequence[int] = WIDE_SEEDS, dt: float = 0.025,
                 readings: Sequence[str] = ("model", "state", "torque")) -> list[WideRow]:
    """The defaults (the plant's DP5 x ``plant_substeps``, the filters' DP5 x ``DEFAULT_SUBSTEPS``) against
    DOP853 on every sample of ``seeds``' runs, per reading: the check of the bars beyond the states
    they were chosen on (:func:`sample_states`' two seeds, every 4th sample)."""
    model = stance_model()
    rows = []
    for reading in readings:
        X, U = sample_states(seeds, every=1, sigma_points=False, readings=(reading,))
        ref = _reference(model, X, U, dt)
        for substeps, bar in ((SimConfig().plant_substeps, PLANT_BAR), (DEFAULT_SUBSTEPS, FILTER_BAR)):
            f = BipedProcess(model, dt=dt, substeps=substeps, integrator=DEFAULT_INTEGRATOR)
            err = np.abs(f(X, U) - ref)[:, :6].max(axis=1)
            worst = int(np.argmax(err))
            rows.append(WideRow(reading, DEFAULT_INTEGRATOR, substeps, bar, len(X), float(err.max()),
                                float(np.quantile(err, 0.99)), int((err > bar).sum()),
                                float(np.abs(X[worst, 6:]).max())))
    return rows


def run_benchmark() -> dict:
    X, U = sample_states()
    rows = measure(X, U)
    return {"rows": rows, "plant": choose(rows, PLANT_BAR), "filter": choose(rows, FILTER_BAR),
            "filter_any": choose(rows, FILTER_BAR, None),
            "filter_any_margin": choose(rows, FILTER_BAR / BAR_MARGIN, None),
            "plant_margin": choose(rows, PLANT_BAR / BAR_MARGIN), "wide": measure_wide()}


def format_report(result: dict) -> str:
    lines = [f"one 25 ms sample against DOP853 (rtol 1e-11) on {result['rows'][0].n_states} states "
             "from closed-loop runs and sigma points:",
             "  integrator   ABA/state  max angle err (rad)  max rate err (rad/s)"]
    for r in result["rows"]:
        name = f"{r.integrator.upper()} x {r.substeps}"
        lines.append(f"  {name:<10} {r.aba_calls:>10}  {r.max_angle_error:>19.2e}  "
                     f"{r.max_rate_error:>20.2e}")
    p, f = result["plant"], result["filter"]
    lines.append(f"cheapest DP5 within {PLANT_BAR:g} rad (plant): x {p.substeps} ({p.aba_calls} ABA calls)")
    if "plant_margin" in result:
        m = result["plant_margin"]
        lines.append(f"cheapest DP5 within {PLANT_BAR / BAR_MARGIN:g} rad (the plant's bar with the default's "
                     f"{BAR_MARGIN:g}x margin): x {m.substeps} ({m.aba_calls} ABA calls)")
    lines.append(f"cheapest DP5 within {FILTER_BAR:g} rad (filters): x {f.substeps} ({f.aba_calls} ABA calls)")
    if "filter_any" in result:
        a = result["filter_any"]
        lines.append(f"cheapest of any method within {FILTER_BAR:g} rad (filters): {a.integrator.upper()} "
                     f"x {a.substeps} ({a.aba_calls} ABA calls)")
    if "filter_any_margin" in result:
        a = result["filter_any_margin"]
        lines.append(f"cheapest of any method within {FILTER_BAR / BAR_MARGIN:g} rad (the filters' bar with the "
                     f"default's {BAR_MARGIN:g}x margin): {a.integrator.upper()} x {a.substeps} ({a.aba_calls} ABA calls)")
    if result.get("wide"):
        lines += [f"the defaults on a wider sample: every sample of seeds {WIDE_SEEDS[0]}-{WIDE_SEEDS[-1]}, "
                  "both presets, no sigma points, per reading:",
                  "  reading  integrator  bar (rad)  states  max err   99th pct  over the bar  |qd| at worst"]
        for w in result["wide"]:
            lines.append(f"  {w.reading:<7}  {w.integrator.upper()} x {w.substeps:<4}  {w.bar:>9.0e}  {w.n_states:>6}  "
                         f"{w.max_angle_error:>7.1e}  {w.p99_angle_error:>8.1e}  {w.n_over_bar:>12}  "
                         f"{w.max_rate_at_worst:>8.1f} rad/s")
    return "\n".join(lines)
