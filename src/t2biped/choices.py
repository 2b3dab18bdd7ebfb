"""Names of the walking loop's configurations, in one light module.

The command line builds its parsers from these without importing
Pinocchio; :mod:`t2biped.sim` validates configurations against them.
"""

CONTROLLERS = ("pid", "ctc", "t1flc", "t2flc")
#: Controllers with fuzzy trunk compensation.
FLC_CONTROLLERS = ("t1flc", "t2flc")
ESTIMATORS = ("none", "srukf", "ukf", "ekf", "pf", "pf-optimal")
PRESETS = ("paper", "calibrated")
#: Gaits: ``paper`` (the paper's step, :mod:`t2biped.gait`, repeated by
#: :mod:`t2biped.walk_plan`) or ``preview`` (ZMP preview control with double
#: support, :mod:`t2biped.gaits.preview`).
GAITS = ("paper", "preview")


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
PLANTS = ("rigid", "mujoco")
#: What each reading means, for tables and the command line.
NOISE_READING_TEXT = {
    "model": "the plant is deterministic; w enters only the estimators' Q (the paper's text on "
             "Figure 3: \"the true trajectories here in the simulations are determined in advance\")",
    "state": "w(k) is added to the true state every sample (the paper's x(k+1) = f(x(k), tau(k)) + w(k) "
             "read literally)",
    "torque": "w is a random joint torque held over each sample (a physical disturbance; Q is the "
              "state covariance it induces over T)",
}
