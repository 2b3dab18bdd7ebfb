"""Wall time of one 41-sample step on the MuJoCo plant against the rigid plant.

Both plants start from the plan's first state and get the plan's inverse
dynamics torques :func:`t2biped.control.joint.feedforward_torques` at the sample
times of :func:`t2biped.gaits.paper_step.plan_step` (T = 0.025 s):

* ``mode="open_loop"``: those torques alone. The MuJoCo robot then
  collapses (hip below half height near sample 20) and later diverges, so
  runs are dropped (``active`` False) once fallen, as the loop does; the
  timing then covers fewer MuJoCo samples (``mujoco_samples``).
* ``mode="computed_torque"`` (default): the paper's eq. (33) on each
  plant's own true state, tracking the same plan (its feed-forward part
  is the same inverse dynamics), which keeps the MuJoCo robot up for the
  whole step. The controller (one CRBA and one RNEA per run and sample)
  is outside the timed calls.

Only the ``step`` calls are timed (reset excluded); the best of
``repeats`` is kept and divided by the batch size: milliseconds of wall
time per run for the whole step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..control.joint import computed_torque, feedforward_torques
from ..errors import ParameterError
from ..gaits.paper_step import GaitParams, GaitPlan, plan_step
from ..loop.registry import PLANT_KINDS
from ..robot.mjcf import ContactParams
from ..robot.model import stance_model
from ..sim import SimConfig, simulate_many
from .mujoco import MujocoPlant
from .plant import Plant
from .rigid import RigidPlant

__all__ = ["PlantTiming", "bench_plants", "MODES"]

MODES = ("computed_torque", "open_loop")


@dataclass(frozen=True)
class PlantTiming:
    """Wall time of one step of ``samples`` samples for a batch of ``batch`` runs."""

    batch: int
    samples: int
    mujoco_ms: float
    """MuJoCo plant, ms per run."""
    rigid_ms: float
    """Rigid (welded-foot, Dormand-Prince) plant, ms per run."""
    mujoco_samples: float
    """Mean number of samples the MuJoCo runs were stepped (fewer if they fell)."""

    @property
    def ratio(self) -> float:
        """MuJoCo time over rigid time."""
        return self.mujoco_ms / self.rigid_ms

    def __str__(self) -> str:
        return (f"B={self.batch:3d} N={self.samples}: mujoco {self.mujoco_ms:8.3f} ms/run, "
                f"rigid {self.rigid_ms:8.3f} ms/run, ratio {self.ratio:.2f} "
                f"(mujoco stepped {self.mujoco_samples:.1f} samples)")


def _time(plant: Plant, x0: np.ndarray, tau: np.ndarray, plan: GaitPlan, model: pin.Model,
          closed: bool, repeats: int) -> tuple[float, float]:
    """Best wall time per run (ms) and the mean number of samples stepped."""
    data = model.createData()
    best, stepped = np.inf, 0.0
    for _ in range(repeats):
        plant.reset(x0)
        active = np.ones(plant.n_runs, dtype=bool)
        elapsed, count = 0.0, 0
        for k, u in enumerate(tau):
            if closed:
                u = np.array([computed_torque(model, data, xi[:6], xi[6:], plan.q[k], plan.qd[k], plan.qdd[k])
                              for xi in plant.x])
            start = time.perf_counter()
            out = plant.step(u, active)
            elapsed += time.perf_counter() - start
            count += int(active.sum())
            active &= ~out.fallen
        best = min(best, elapsed)
        stepped = count / plant.n_runs
    return 1e3 * best / plant.n_runs, stepped


def bench_plants(batch_sizes: tuple[int, ...] = (1, 20), samples: int | None = None,
                 contact: ContactParams | None = None, repeats: int = 3,
                 mode: str = "computed_torque", verbose: bool = True) -> list[PlantTiming]:
    """Time the MuJoCo and rigid plants on the same feed-forward torques.

    ``samples``: how many samples of the step (default all 41); ``contact``:
    the MuJoCo substep and contact preset (default 0.5 ms, Euler); ``mode``:
    "computed_torque" or "open_loop" (module docstring).
    Returns one :class:`PlantTiming` per batch size (printed if ``verbose``).
    """
    gait = GaitParams()
    plan = plan_step(gait)
    n = len(plan) if samples is None else int(samples)
    if not 1 <= n <= len(plan):
        raise ParameterError(f"samples must lie in [1, {len(plan)}], got {samples!r}")
    if repeats < 1 or any(b < 1 for b in batch_sizes):
        raise ParameterError("repeats and every batch size must be >= 1")
    if mode not in MODES:
        raise ParameterError(f"mode must be one of {MODES}, got {mode!r}")
    model = stance_model()
    ff = feedforward_torques(model, plan.q, plan.qd, plan.qdd)[:n]
    x_start = np.concatenate([plan.q[0], plan.qd[0]])
    rows = []
    for batch in batch_sizes:
        x0 = np.repeat(x_start[None], batch, axis=0)
        tau = np.repeat(ff[:, None, :], batch, axis=1)
        closed = mode == "computed_torque"
        mj, stepped = _time(MujocoPlant(dt=gait.dt, n_runs=batch, contact=contact), x0, tau, plan, model, closed, repeats)
        rigid, _ = _time(RigidPlant(model, gait.dt, n_runs=batch), x0, tau, plan, model, closed, repeats)
        row = PlantTiming(batch=batch, samples=n, mujoco_ms=mj, rigid_ms=rigid, mujoco_samples=stepped)
        if verbose:
            print(row)
        rows.append(row)
    return rows


def bench_closed_loop(batch_sizes: tuple[int, ...] = (1, 10), repeats: int = 2) -> list[dict]:
    """Wall time per run of the whole Figure 2 loop (:func:`t2biped.sim.simulate_many`,
    T2FLC + SRUKF, calibrated preset, noise-free) on each plant: what a user waits for."""

    rows = []
    for batch in batch_sizes:
        times = {}
        for plant in PLANT_KINDS:
            config = SimConfig(preset="calibrated", process_noise=0.0, measurement_noise=0.0, plant=plant)
            simulate_many(config, [0])  # warm-up: models, presets, plans
            best = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                simulate_many(config, list(range(batch)))
                best = min(best, time.perf_counter() - t0)
            times[plant] = 1000.0 * best / batch
        rows.append({"batch": batch, "rigid_ms": times["rigid"], "mujoco_ms": times["mujoco"],
                     "ratio": times["mujoco"] / times["rigid"]})
    return rows


def run_benchmark() -> dict:
    """Both benchmarks: the plants alone (computed torque) and the closed loop."""
    return {"plants": bench_plants(verbose=False), "loop": bench_closed_loop()}


def format_report(result: dict) -> str:
    lines = ["plants alone, one 41-sample step (computed torque outside the timing):"]
    lines += [f"  {row}" for row in result["plants"]]
    lines.append("closed loop (simulate_many, t2flc+srukf@calibrated, noise-free), ms per run:")
    for row in result["loop"]:
        verdict = "met" if row["ratio"] <= 2.0 else "MISSED"
        lines.append(f"  B = {row['batch']:>3}: rigid {row['rigid_ms']:7.1f}  mujoco {row['mujoco_ms']:7.1f}  "
                     f"MuJoCo/rigid {row['ratio']:.2f}  (target <= 2: {verdict})")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    for m in MODES:
        print(f"mode={m}")
        bench_plants(mode=m)
