"""moved to t2biped.dynamics.touchdown"""
import sys

from .dynamics import touchdown as _mod

sys.modules[__name__] = _mod
