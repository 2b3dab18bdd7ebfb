"""moved to t2biped.control.ik_box"""
import sys

from .control import ik_box as _mod

sys.modules[__name__] = _mod
