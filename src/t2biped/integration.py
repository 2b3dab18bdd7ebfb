"""moved to t2biped.dynamics.integration"""
import sys

from .dynamics import integration as _mod

sys.modules[__name__] = _mod
