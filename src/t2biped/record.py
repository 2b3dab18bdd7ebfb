"""moved to t2biped.records.record"""
import sys

from .records import record as _mod

sys.modules[__name__] = _mod
