"""The trunk controllers, by their old address: :class:`T2FLC` (:mod:`t2biped.fuzzy.t2flc`) and
:class:`T1FLC` (:mod:`t2biped.fuzzy.t1flc`), on :mod:`t2biped.fuzzy.flc_base`."""

from __future__ import annotations

from t2biped.fuzzy.flc_base import CHUNK, CLIP_WIDTHS
from t2biped.fuzzy.t1flc import T1FLC
from t2biped.fuzzy.t2flc import T2FLC

__all__ = ["T2FLC", "T1FLC", "CLIP_WIDTHS", "CHUNK"]
