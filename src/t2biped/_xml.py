"""moved to t2biped.robot._xml"""
import sys

from .robot import _xml as _mod

sys.modules[__name__] = _mod
