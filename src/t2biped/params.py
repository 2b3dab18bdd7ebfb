"""moved to t2biped.robot.params"""
import sys

from .robot import params as _mod

sys.modules[__name__] = _mod
