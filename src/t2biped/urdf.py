"""moved to t2biped.robot.urdf"""
import sys

from .robot import urdf as _mod

sys.modules[__name__] = _mod
