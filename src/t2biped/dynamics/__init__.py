"""What moves the robot: the discrete process and measurement models (``process``, the paper's eq. 12-16),
the integrators' accuracy study (``integration``), the impact and the leg exchange (``exchange``: impact map
and mirror), the estimates carried across it (``exchange_maps``), and a tracked gait's touch-down
(``touchdown``).

Import the module you need (``from t2biped.dynamics.process import BipedProcess``); the package itself
exports nothing. Code written against the old module ``t2biped.dynamics`` (before 0.x's move, issue 20):
``python tools/rewrite_imports.py TREE`` rewrites it.
"""
