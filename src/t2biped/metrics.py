"""moved to t2biped.records.metrics"""
import sys

from .records import metrics as _mod

sys.modules[__name__] = _mod
