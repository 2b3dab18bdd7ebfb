r"""The tuning objective: tip rate first, then mean MZSM, in closed loop.

:func:`evaluate` decodes theta into a preset (:class:`~t2biped.tuning.params.ParamSpace`),
builds its controller in memory (:class:`~t2biped.fuzzy.T2FLC` or
:class:`~t2biped.fuzzy.T1FLC`), places it in our frames
(:class:`~t2biped.control.trunk.TrunkCompensator`, identity
:class:`~t2biped.control.trunk.FrameMap` by default: the template's frames, ours for
``calibrated``) and runs the Figure 2 loop for every training seed in
lockstep, :func:`t2biped.sim.simulate_many` with ``errors="return"``.

Per run r (n runs): it *fails* if it tipped or fell (``summarize``:
``tipped``, the true ZMP left the sole at some sample, or ``fell``) or the
simulation diverged (a :class:`~t2biped.errors.SimulationError` in its
place). Its margin m_r is its MZSM (eq. 34, m), a diverged run counting
the worst value -h, with h = sole_length / 2 (0.05 m by default).

.. math::

    \mathrm{tip\_rate} = \frac{\#\{\text{failed runs}\}}{n},\qquad
    \overline{m} = \frac{1}{n}\sum_r m_r

Scalar to minimize (:func:`score`):

.. math::

    J = \mathrm{tip\_rate} + \frac{h - \mathrm{clip}(\overline{m}, -h, h)}{2h\,(n + 1)}

Why it is lexicographic: the tip rate takes only the values k/n, k = 0..n.
The second term lies in [0, 1/(n+1)], strictly less than the step 1/n
between tip rates, so a configuration with fewer failed runs always has
the smaller J, whatever the margins (k/n + 1/(n+1) < (k+1)/n); among equal
tip counts J decreases strictly with the mean MZSM. The clip is only
active below -h: a margin can never exceed h (the ZMP at the sole's middle
is at distance h from both edges), and a mean MZSM below -h means runs far
off the sole, all failed; those tie.

Model uncertainty: ``model_error`` / ``payload`` (see
:mod:`t2biped.robot.uncertainty`) are passed to ``SimConfig`` fields of those
names when :class:`~t2biped.sim.SimConfig` has them; until the loop
supports them a non-zero value raises NotImplementedError (zero is the
nominal plant and needs nothing).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from t2biped.control.trunk import FrameMap, TrunkCompensator
from t2biped.errors import ParameterError, SimulationError
from t2biped.fuzzy import T1FLC, T2FLC
from t2biped.sim import SimConfig, simulate_many, summarize
from t2biped.tuning.params import KINDS, ParamSpace

__all__ = ["evaluate", "score", "Objective", "controller_for", "run_outcomes"]


def controller_for(preset: Any, kind: str):
    """The in-memory controller of a preset: T2FLC for ``kind="t2"``, T1FLC for ``"t1"``."""

    if kind not in KINDS:
        raise ParameterError(f"kind must be one of {KINDS}, got {kind!r}")
    return T2FLC(preset) if kind == "t2" else T1FLC(preset)


def _check_seeds(seeds: Sequence[int]) -> list[int]:
    try:
        out = list(seeds)
    except TypeError:
        raise ParameterError(f"seeds must be a sequence of non-negative integers, got {seeds!r}") from None
    if not out:
        raise ParameterError("seeds must hold at least one seed")
    for s in out:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ParameterError(f"seeds must be non-negative integers, got {s!r}")
    return [int(s) for s in out]


def _config_for(sim_config: Any, kind: str, model_error: float | None, payload: float | None):

    if not isinstance(sim_config, SimConfig):
        raise ParameterError(f"sim_config must be a t2biped.sim.SimConfig, got {type(sim_config).__name__}")
    if not sim_config.uses_flc:
        raise ParameterError(f"sim_config.controller must be a fuzzy controller (t1flc/t2flc), "
                             f"got {sim_config.controller!r}")
    changes: dict[str, Any] = {"controller": f"{kind}flc"}
    names = {f.name for f in dataclasses.fields(SimConfig)}
    for name, value in (("model_error", model_error), ("payload", payload)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}")
        if name in names:
            changes[name] = value
        elif value != 0:
            raise NotImplementedError(
                f"{name}={value!r} needs SimConfig.{name}, which this version of t2biped.sim does not have "
                f"(the loop must draw the plant with t2biped.robot.uncertainty.plant_params_for_seed)")
    return dataclasses.replace(sim_config, **changes)


def run_outcomes(results: Sequence[Any], half_sole: float) -> tuple[np.ndarray, np.ndarray]:
    """Per run (failed?, MZSM) from ``simulate_many(..., errors="return")``
    results: a SimulationError is a failed run with MZSM -half_sole."""

    failed = np.empty(len(results), dtype=bool)
    mzsm = np.empty(len(results))
    for i, r in enumerate(results):
        if isinstance(r, SimulationError):
            failed[i], mzsm[i] = True, -half_sole
        else:
            s = summarize(r)
            failed[i], mzsm[i] = bool(s["tipped"] or s["fell"]), float(s["mzsm"])
    return failed, mzsm


def evaluate(theta: Sequence[float] | np.ndarray, kind: str, sim_config: Any, seeds: Sequence[int], *,
             space: ParamSpace | None = None, model_error: float | None = None,
             payload: float | None = None, frame_map: FrameMap = FrameMap()) -> tuple[float, float]:
    """``(tip_rate, mean_mzsm)`` of the controller theta describes (module doc).

    Parameters
    ----------
    theta:
        Parameter vector of ``space``.
    kind:
        ``"t2"`` (T2FLC) or ``"t1"`` (T1FLC); must equal ``space.kind``.
        The configuration's ``controller`` is set to match (``t2flc`` / ``t1flc``).
    sim_config:
        The loop's :class:`~t2biped.sim.SimConfig` (noise reading, estimator,
        plant, gait, ...); its ``controller`` must be a fuzzy one.
    seeds:
        Training seeds, one run each (non-negative ints).
    space:
        Default ``ParamSpace("calibrated", kind=kind)``.
    model_error, payload:
        See the module docstring (None: leave the configuration's own).
    frame_map:
        Frames of the preset relative to ours (default identity).

    Returns
    -------
    (tip_rate, mean_mzsm):
        Fraction of failed runs in [0, 1]; mean MZSM (m).
    """
    if kind not in KINDS:
        raise ParameterError(f"kind must be one of {KINDS}, got {kind!r}")
    space = ParamSpace("calibrated", kind=kind) if space is None else space
    if not isinstance(space, ParamSpace):
        raise ParameterError(f"space must be a ParamSpace, got {type(space).__name__}")
    if space.kind != kind:
        raise ParameterError(f"kind {kind!r} differs from the space's kind {space.kind!r}")
    seeds = _check_seeds(seeds)
    config = _config_for(sim_config, kind, model_error, payload)

    compensator = TrunkCompensator(controller_for(space.decode(theta), kind), frame_map)
    results = simulate_many(config, seeds, compensator=compensator, errors="return")
    failed, mzsm = run_outcomes(results, 0.5 * config.biped.sole_length)
    return float(failed.mean()), float(mzsm.mean())


def score(tip_rate: float, mean_mzsm: float, n_runs: int, half_sole: float = 0.05) -> float:
    """J = tip_rate + (h - clip(mzsm, -h, h)) / (2 h (n + 1)), h = ``half_sole`` (m).

    Lexicographic in (tip rate, -mean MZSM) for tip rates that are multiples
    of 1/n: see the module docstring.
    """
    if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
        raise ParameterError(f"n_runs must be an integer >= 1, got {n_runs!r}")
    if not (math.isfinite(half_sole) and half_sole > 0):
        raise ParameterError(f"half_sole must be a finite length > 0 (m), got {half_sole!r}")
    if not (math.isfinite(tip_rate) and 0 <= tip_rate <= 1):
        raise ParameterError(f"tip_rate must lie in [0, 1], got {tip_rate!r}")
    if math.isnan(mean_mzsm):
        raise ParameterError("mean_mzsm is NaN")
    h = float(half_sole)
    m = min(max(float(mean_mzsm), -h), h)
    return float(tip_rate + (h - m) / (2.0 * h * (n_runs + 1)))


@dataclass(frozen=True)
class Objective:
    """The picklable scalar objective ``J(theta)`` for the optimizer.

    ``Objective(sim_config, seeds, kind="t2")(theta)`` = :func:`score` of
    :func:`evaluate`; fields as in :func:`evaluate`.
    """

    sim_config: Any
    seeds: tuple[int, ...]
    kind: str = "t2"
    space: ParamSpace | None = None
    model_error: float | None = None
    payload: float | None = None
    frame_map: FrameMap = field(default_factory=FrameMap)

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeds", tuple(_check_seeds(self.seeds)))
        if self.kind not in KINDS:
            raise ParameterError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if self.space is None:
            object.__setattr__(self, "space", ParamSpace("calibrated", kind=self.kind))
        # Validate the configuration now, not in the first worker.
        _config_for(self.sim_config, self.kind, self.model_error, self.payload)

    @property
    def bounds(self) -> np.ndarray:
        """The space's (D, 2) bounds."""
        return self.space.bounds

    def evaluate(self, theta: Sequence[float] | np.ndarray) -> tuple[float, float]:
        """``(tip_rate, mean_mzsm)`` of theta."""
        return evaluate(theta, self.kind, self.sim_config, self.seeds, space=self.space,
                        model_error=self.model_error, payload=self.payload, frame_map=self.frame_map)

    def __call__(self, theta: Sequence[float] | np.ndarray) -> float:
        tip, mzsm = self.evaluate(theta)
        return score(tip, mzsm, len(self.seeds), 0.5 * self.sim_config.biped.sole_length)

    def problem(self) -> dict[str, Any]:
        """Every setting that changes ``J``, flat and JSON-plain: the kind,
        the training seeds, the parameter space (template, widths, centres),
        the model error and payload, the frame map and every field of the
        loop's :class:`~t2biped.loop.config.SimConfig` (nested ones dotted, e.g.
        ``gait.steps``). A tuning checkpoint carries it, so that a
        checkpoint of another problem is refused, naming the keys that differ."""

        space = self.space
        out: dict[str, Any] = {
            "kind": self.kind, "training_seeds": list(self.seeds),
            "template": space.template.name, "widths": space.widths,
            "input_centres": space.input_centres, "monotone": space.monotone,
            "max_width_scale": space.max_width_scale, "max_width_sigmas": space.max_width_sigmas,
            "centre_bounds": {k: list(v) for k, v in sorted(dict(space.centre_bounds).items())},
            "theta_names": list(space.names),
            "model_error": self.model_error, "payload": self.payload,
            "frame_map": dataclasses.asdict(self.frame_map),
        }
        _flatten("sim_config", dataclasses.asdict(self.sim_config), out)
        return {k: _json_plain(v) for k, v in out.items()}

    def describe(self) -> str:
        """One line for provenance records."""
        return (f"J = tip_rate + (h - clip(mean_mzsm, -h, h)) / (2 h (n + 1)), h = sole/2, n = {len(self.seeds)} "
                f"runs; {self.kind.upper()}FLC in closed loop (t2biped.tuning.objective)")


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """``out[prefix.key...] = leaf`` for every leaf of nested dicts."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}", v, out)
    else:
        out[prefix] = value


def _json_plain(value: Any) -> Any:
    """``value`` as plain JSON types (numpy scalars and tuples converted,
    anything else by ``repr``), so that it compares equal after a round trip."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, dict):
        return {str(k): _json_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_plain(v) for v in value]
    return repr(value)
