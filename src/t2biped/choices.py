"""Names of the walking loop's configurations, in one light module.

The command line builds its parsers from these without importing
Pinocchio; :mod:`t2biped.sim` validates configurations against them. The
plant, estimator and controller names come from the one table of names,
:mod:`t2biped.loop.registry`.
"""

from .loop.registry import CONTROLLER_KINDS, ESTIMATOR_KINDS, GAIT_KINDS, PLANT_KINDS

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

CONTROLLERS = tuple(CONTROLLER_KINDS)
#: Controllers with fuzzy trunk compensation.
FLC_CONTROLLERS = tuple(name for name, kind in CONTROLLER_KINDS.items() if kind.fuzzy)
ESTIMATORS = tuple(ESTIMATOR_KINDS)
PRESETS = ("paper", "calibrated", "walk")
#: Most steps of a walk (``GaitParams.steps``, the CLI's ``--steps``): 1000
#: steps are 1000 s of the loop, 40,000 samples at the paper's timing.
MAX_STEPS = 1000
#: Gaits: ``paper`` (the paper's step, :mod:`t2biped.gaits.paper_step`, repeated by
#: :mod:`t2biped.gaits.paper_walk`) or ``preview`` (ZMP preview control with double
#: support, :mod:`t2biped.gaits.preview`).
GAITS = tuple(GAIT_KINDS)


def is_preset_file(text: object) -> bool:
    """True for the path of an existing ``.toml`` preset file (a tuned one):
    the other kind of preset SimConfig, ConfigSpec and the CLI accept."""
    from pathlib import Path

    return isinstance(text, str) and text.endswith(".toml") and Path(text).is_file()
#: Where the process noise w(k) enters (see :class:`t2biped.sim.SimConfig`):
#: ``state`` (added to the true state, the paper's equation read literally),
#: ``model`` (only in the estimators' Q, the paper's text on Figure 3: the
#: simulated truth is deterministic), ``torque`` (a random joint torque held
#: over each sample, a physical disturbance).
NOISE_READINGS = ("state", "model", "torque")
#: The true dynamics: ``rigid`` (the paper's welded stance foot) or
#: ``mujoco`` (a contact simulation in which the foot can tip).
PLANTS = tuple(PLANT_KINDS)
#: What each reading means, for tables and the command line.
NOISE_READING_TEXT = {
    "model": "the plant is deterministic; w enters only the estimators' Q (the paper's text on "
             "Figure 3: \"the true trajectories here in the simulations are determined in advance\")",
    "state": "w(k) is added to the true state every sample (the paper's x(k+1) = f(x(k), tau(k)) + w(k) "
             "read literally)",
    "torque": "w is a random joint torque held over each sample (a physical disturbance; Q is the "
              "state covariance it induces over T)",
}
