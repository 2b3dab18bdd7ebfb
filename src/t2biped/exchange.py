"""moved to t2biped.dynamics.exchange"""
import sys

from .dynamics import exchange as _mod

sys.modules[__name__] = _mod
