"""Walking gaits beside the paper's one step (:mod:`t2biped.gait`).

* :mod:`.preview` -- ZMP preview control (Kajita et al. 2003) on the
  cart-table model with finite double support: :class:`PreviewGaitParams`,
  :func:`plan_preview_walk`, :class:`PreviewPlan`.
"""

from .preview import (PreviewGaitParams, PreviewPlan, plan_preview_walk, preview_gains,
                      preview_track)

__all__ = ["PreviewGaitParams", "PreviewPlan", "plan_preview_walk", "preview_gains", "preview_track"]
