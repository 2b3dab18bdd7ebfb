"""moved to t2biped.robot.uncertainty"""
import sys

from .robot import uncertainty as _mod

sys.modules[__name__] = _mod
