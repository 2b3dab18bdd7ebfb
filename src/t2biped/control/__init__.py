"""Control: the joint controllers (``joint``: computed torque, the paper's eq. 33, and the PID baseline),
the trunk's IK box (``ik_box``), the fuzzy trunk compensator in the paper's frames (``trunk``), the
walk's whole-body computed torque over the planned contacts (``whole_body``), and the sampled loop's
stability (``stability``: spectral radius).

Import the module you need (``from t2biped.control.joint import PID``); the package itself
exports nothing. Code written against the old module ``t2biped.control`` (before 0.x's move, issue 20):
``python tools/rewrite_imports.py TREE`` rewrites it.
"""
