"""moved to t2biped.robot.mjcf"""
import sys

from .robot import mjcf as _mod

sys.modules[__name__] = _mod
