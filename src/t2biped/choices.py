"""Names of the walking loop's configurations, in one light module.

The command line builds its parsers from these without importing
Pinocchio; :mod:`t2biped.sim` validates configurations against them.
"""

CONTROLLERS = ("pid", "ctc", "t1flc", "t2flc")
#: Controllers with fuzzy trunk compensation.
FLC_CONTROLLERS = ("t1flc", "t2flc")
ESTIMATORS = ("none", "srukf", "ukf", "ekf", "pf", "pf-optimal")
PRESETS = ("paper", "calibrated")
