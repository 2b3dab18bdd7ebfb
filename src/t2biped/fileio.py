"""moved to t2biped.records.safe_files"""
import sys

from .records import safe_files as _mod

sys.modules[__name__] = _mod
