"""What moves the robot: the discrete process and measurement models (``process``, the paper's eq. 12-16),
the integrators' accuracy study (``integration``), the impact and the leg exchange (``exchange``: impact map
and mirror), the estimates carried across it (``exchange_maps``), and a tracked gait's touch-down
(``touchdown``).

Import the module you need (``from t2biped.dynamics.process import BipedProcess``). Until the issue-20
rewrite (``E-rewrite.py TREE --drop-aliases``) the package also re-exports the names of the old module
``t2biped.dynamics`` (today's ``process``), the same objects, so ``from t2biped.dynamics import
BipedProcess`` keeps working; they are the lines between the markers, which the rewrite deletes.
"""

# E-rewrite: re-exports begin
from .process import (ABA_BACKENDS, DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, TABLEAUS,  # noqa: F401
                      BipedProcess, MeasurementModel, RungeKuttaTableau)
# E-rewrite: re-exports end
