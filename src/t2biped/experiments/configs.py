"""Configurations of the experiments, their labels and the paper's numbers.

A configuration label is ``CONTROLLER[+ESTIMATOR][@PRESET]``:
``pid``, ``ctc``, ``t2flc`` (= ``t2flc+none@paper``), ``t2flc+srukf``,
``t1flc+srukf@calibrated``. The estimator defaults to ``none`` (the
controllers read the noisy measurement) and the preset to ``paper``; the
preset matters only for the fuzzy controllers (t1flc, t2flc) and is left out
of the labels of the others.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from ..choices import CONTROLLERS, ESTIMATORS, PRESETS, is_preset_file
from ..loop.registry import controller_kind, estimator_kind

# Imports inside functions are lazy on purpose: the command line imports this module to build its parsers, and
# the simulation (Pinocchio) and SciPy load on first use.

__all__ = [
    "ConfigSpec", "parse_config", "parse_config_list", "parse_noise_list", "table3_configs",
    "PAPER_TABLE3", "PAPER_NOISE", "PAPER_FIG4_MSE", "PAPER_FIG4_NOTE", "FIGURE3_ESTIMATOR", "figure3_estimator", "PAPER_FIG4_TIME", "FIGURE3_JOINTS",
]

#: The paper's noise level (variance of every component of w and v).
PAPER_NOISE = 1e-3

#: Table 3 of the paper: MZSM (m) without noise and with w, v ~ N(0, 1e-3),
#: by (controller, estimator). The paper has no computed-torque-only row.
PAPER_TABLE3: dict[tuple[str, str], tuple[float, float]] = {
    ("pid", "none"): (0.0238, -0.0003),
    ("t1flc", "none"): (0.0323, 0.0028),
    ("t2flc", "none"): (0.0347, 0.0040),
    ("t1flc", "srukf"): (0.0340, 0.0325),
    ("t2flc", "srukf"): (0.0346, 0.0341),
}

#: Figure 4 (closest reading of a scrambled extraction): MSE over 100 runs.
#: The particle filter's is given only as "about as low as the SRUKF's".
PAPER_FIG4_MSE: dict[str, float | None] = {"ekf": 5.5e-4, "ukf": 4.0e-4, "srukf": 3.2e-4, "pf": None}
#: The estimator whose run the paper's Figure 3 shows.
FIGURE3_ESTIMATOR = "srukf"
#: What Figure 4 says instead of a number.
PAPER_FIG4_NOTE: dict[str, str] = {"pf": "about as low as SRUKF"}
#: Figure 4 execution time per run (s, MATLAB 7.0), as (low, high): the
#: paper gives 0.05-0.09 s for EKF/UKF/SRUKF together and 0.59 s for the PF.
PAPER_FIG4_TIME: dict[str, tuple[float, float]] = {
    "ekf": (0.05, 0.09), "ukf": (0.05, 0.09), "srukf": (0.05, 0.09), "pf": (0.59, 0.59)}

#: Joint names in the state order (the paper's Figure 3).
FIGURE3_JOINTS = ("stance ankle", "stance knee", "stance hip", "swing hip", "swing knee", "swing ankle")

@dataclass(frozen=True)
class ConfigSpec:
    """Controller, estimator and fuzzy preset of one configuration."""

    controller: str
    estimator: str = "none"
    preset: str = "paper"

    def __post_init__(self) -> None:

        if self.controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {self.controller!r}; choose from {', '.join(CONTROLLERS)}")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"unknown estimator {self.estimator!r}; choose from {', '.join(ESTIMATORS)}")
        if self.preset not in PRESETS:

            if not is_preset_file(self.preset):
                raise ValueError(f"unknown fuzzy preset {self.preset!r}; choose from {', '.join(PRESETS)} "
                                 "or give an existing PRESET.toml (e.g. from t2biped tune)")

    @property
    def uses_flc(self) -> bool:
        return controller_kind(self.controller).fuzzy

    @property
    def label(self) -> str:
        out = f"{self.controller}+{self.estimator}" if estimator_kind(self.estimator).filters else self.controller
        return f"{out}@{self.preset}" if self.uses_flc else out

    @property
    def display(self) -> str:
        """The paper's way of naming it: 'T2FLC (with SRUKF)'."""
        name = controller_kind(self.controller).paper_name
        est = f"with {self.estimator.upper()}" if estimator_kind(self.estimator).filters else "without SRUKF"
        return f"{name} ({est})"

    @property
    def paper_table3(self) -> tuple[float, float] | None:
        return PAPER_TABLE3.get((self.controller, self.estimator))

    def sim_kwargs(self, process_noise: float, measurement_noise: float, **extra: Any) -> dict[str, Any]:
        out = {"controller": self.controller, "estimator": self.estimator, "preset": self.preset,
               "process_noise": float(process_noise), "measurement_noise": float(measurement_noise)}
        out.update(extra)
        return out


def parse_config(label: str) -> ConfigSpec:
    """``'t2flc+srukf@calibrated'`` -> ConfigSpec; ValueError naming the problem."""
    text = label.strip().lower()
    if not text:
        raise ValueError("empty configuration label; use CONTROLLER[+ESTIMATOR][@PRESET], e.g. t2flc+srukf")
    body, _, preset = text.partition("@")
    controller, _, estimator = body.partition("+")
    try:
        return ConfigSpec(controller.strip(), estimator.strip() or "none", preset.strip() or "paper")
    except ValueError as exc:
        raise ValueError(f"configuration {label!r}: {exc} (format CONTROLLER[+ESTIMATOR][@PRESET])") from None


def parse_config_list(text: str | Sequence[str]) -> list[ConfigSpec]:
    items = text.split(",") if isinstance(text, str) else list(text)
    configs = [parse_config(item) for item in items if item.strip()]
    if not configs:
        raise ValueError("no configuration given")
    labels = [c.label for c in configs]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise ValueError(f"configuration(s) given twice: {', '.join(dup)}")
    return configs


def parse_noise_list(text: str | Sequence[str]) -> list[float]:
    """'none,paper' or '0,1e-3,1e-4' -> variances; ValueError naming the bad one."""
    from ..sim import parse_noise

    items = text.split(",") if isinstance(text, str) else list(text)
    out: list[float] = []
    for item in items:
        if not str(item).strip():
            continue
        try:
            out.append(parse_noise(str(item).strip()))
        except ValueError as exc:
            raise ValueError(f"--noise: {exc}") from None
    if not out:
        raise ValueError("--noise: no noise level given")
    if len(set(out)) != len(out):
        raise ValueError(f"--noise: a noise level is given twice ({text})")
    return out


def table3_configs(presets: Sequence[str] = ("paper", "calibrated")) -> list[ConfigSpec]:
    """PID, computed torque alone, then for each fuzzy preset T1FLC and T2FLC
    without and with the SRUKF (the rows of the paper's Table 3, plus CTC)."""
    out = [ConfigSpec("pid"), ConfigSpec("ctc")]
    for preset in presets:
        out += [ConfigSpec("t1flc", "none", preset), ConfigSpec("t2flc", "none", preset),
                ConfigSpec("t1flc", "srukf", preset), ConfigSpec("t2flc", "srukf", preset)]
    return out


def figure3_estimator(estimators: Sequence[str]) -> str:
    """The estimator of a Figure 3 drawn from a run of ``estimators``: the paper's, if it ran."""
    return FIGURE3_ESTIMATOR if FIGURE3_ESTIMATOR in estimators else estimators[0]
