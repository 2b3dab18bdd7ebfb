"""moved to t2biped.robot.zmp"""
import sys

from .robot import zmp as _mod

sys.modules[__name__] = _mod
