"""moved to t2biped.dynamics.exchange_maps"""
import sys

from .dynamics import exchange_maps as _mod

sys.modules[__name__] = _mod
