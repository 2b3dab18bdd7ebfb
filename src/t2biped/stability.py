"""moved to t2biped.control.stability"""
import sys

from .control import stability as _mod

sys.modules[__name__] = _mod
