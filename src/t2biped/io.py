"""moved to t2biped.records.run_files"""
import sys

from .records import run_files as _mod

sys.modules[__name__] = _mod
