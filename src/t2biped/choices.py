"""Names of the walking loop's configurations, in one light module.

The command line builds its parsers from these without importing
Pinocchio; :mod:`t2biped.sim` validates configurations against them.
"""

CONTROLLERS = ("pid", "ctc", "t1flc", "t2flc")
#: Controllers with fuzzy trunk compensation.
FLC_CONTROLLERS = ("t1flc", "t2flc")
ESTIMATORS = ("none", "srukf", "ukf", "ekf", "pf", "pf-optimal")
PRESETS = ("paper", "calibrated")
#: Where the process noise w(k) enters (see :class:`t2biped.sim.SimConfig`):
#: ``state`` (added to the true state, the paper's equation read literally),
#: ``model`` (only in the estimators' Q, the paper's text on Figure 3: the
#: simulated truth is deterministic), ``torque`` (a random joint torque held
#: over each sample, a physical disturbance).
NOISE_READINGS = ("state", "model", "torque")
#: The true dynamics: ``rigid`` (the paper's welded stance foot) or
#: ``mujoco`` (a contact simulation in which the foot can tip).
PLANTS = ("rigid", "mujoco")
