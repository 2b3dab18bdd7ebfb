"""Control: the joint controllers (``joint``: computed torque, the paper's eq. 33, and the PID baseline),
the trunk's IK box (``ik_box``), and the sampled loop's stability (``stability``: spectral radius).

Import the module you need (``from t2biped.control.joint import PID``). Until the issue-20 rewrite
(``E-rewrite.py TREE --drop-aliases``) the package also re-exports the names of the old module
``t2biped.control`` (today's ``joint``), the same objects, so ``from t2biped.control import PID`` keeps
working; they are the lines between the markers, which the rewrite deletes.
"""

# E-rewrite: re-exports begin
from .joint import (PID, ComputedTorqueGains, PIDGains, _computed_torque_unchecked, _gain,  # noqa: F401
                    _triangles, computed_torque, feedforward_torques)
# E-rewrite: re-exports end
