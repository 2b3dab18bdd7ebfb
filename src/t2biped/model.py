"""moved to t2biped.robot.model"""
import sys

from .robot import model as _mod

sys.modules[__name__] = _mod
