"""The paper's gait as a :class:`~t2biped.gaits.base.Gait`: its single-support step, repeated.

The step itself is :mod:`t2biped.gaits.paper_step` (:class:`~t2biped.gaits.paper_step.GaitParams`,
:func:`~t2biped.gaits.paper_step.plan_step`); ``GaitParams.steps`` > 1 repeats it in
each step's own stance frame (:func:`t2biped.gaits.paper_walk.plan_walk`, which
with one step is :func:`~t2biped.gaits.paper_step.plan_step` bit for bit). The plan is
what the stage loop runs (:mod:`t2biped.loop.lockstep`).
"""

from __future__ import annotations

from typing import Any

from ..robot.params import BipedParams
from .base import Gait
from .paper_step import GaitParams
from .paper_walk import WalkPlan, plan_walk

__all__ = ["PaperGait"]


class PaperGait(Gait):
    """The paper's step, ``settings.steps`` times: single support only, the support exchanged
    instantaneously at each touch-down (:class:`~t2biped.gaits.paper_walk.WalkPlan`).

    What it promises about the ZMP: nothing (:meth:`zmp_in_support` is all False). It plans
    the hip and the swing ankle, not the ZMP: with the defaults (hip at constant speed from
    above the heel to above the toe) the planned multibody ZMP stays on the stance sole at
    every sample but the plan's last, the touch-down at t = Tc, where it is 1.5 mm past the
    toe; a rest-to-rest hip (``hip_profile="quintic"``) puts it 14 mm off the sole
    (``tests/test_gait_contract.py`` measures both). The loop measures the true ZMP instead.
    """

    name = "paper"
    settings_type = GaitParams

    @classmethod
    def from_config(cls, config: Any) -> "PaperGait":
        """``config.gait`` (a :class:`~t2biped.loop.config.SimConfig`'s)."""
        return cls(config.gait)

    def plan(self, params: BipedParams) -> WalkPlan:
        """:func:`~t2biped.gaits.paper_walk.plan_walk` of the settings for the robot ``params``."""
        return plan_walk(self.settings, self.robot(params))
