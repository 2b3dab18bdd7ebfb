"""Gaits: the interface (:mod:`.base`: :class:`Gait` -> :class:`Plan`, its phases) and the gaits.

* :mod:`.base` -- :class:`Gait`, :class:`Plan`, :class:`Phase`: what every gait
  is and what every plan carries (per-sample contacts, support polygon,
  phase; the phases made from them).
* :mod:`.paper` -- :class:`PaperGait`: the paper's single-support step
  (:mod:`t2biped.gaits.paper_step`), repeated by :func:`t2biped.gaits.paper_walk.plan_walk`.
* :mod:`.preview` -- ZMP preview control (Kajita et al. 2003) on the
  cart-table model with finite double support: :class:`PreviewGaitParams`,
  :func:`plan_preview_walk`, :class:`PreviewPlan`, :class:`PreviewGait`.

The preview names are imported on first use (PEP 562 ``__getattr__``), not
here: :mod:`t2biped.gaits.paper_step` imports :mod:`.base`, which imports this package
first, and :mod:`.preview` imports :mod:`t2biped.gaits.paper_step`; an eager import
here would run :mod:`.preview` while :mod:`t2biped.gaits.paper_step` is half-defined.
"""

from .base import Gait, Phase, Plan

__all__ = ["Gait", "Phase", "Plan", "PreviewGaitParams", "PreviewPlan", "PreviewGait", "plan_preview_walk",
           "preview_gains", "preview_track"]

_PREVIEW = ("PreviewGaitParams", "PreviewPlan", "PreviewGait", "plan_preview_walk", "preview_gains",
            "preview_track")


def __getattr__(name: str):
    if name in _PREVIEW:
        from . import preview
        return getattr(preview, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
