"""Interval type-2 fuzzy logic for the trunk controller, usable on its own.

Contents (one concept per module):

* :mod:`~t2biped.fuzzy.sets`: Gaussian type-1 set and the IT2 Gaussian with
  uncertain mean (paper eq. 21-22), vectorized, with log-space variants.
* :mod:`~t2biped.fuzzy.type_reduction`: centre-of-sets type reduction
  :func:`km_cos` by an exact non-iterative method, Karnik-Mendel or
  enhanced KM (paper eq. 28-30), batched.
* :mod:`~t2biped.fuzzy.centroid`: centroid interval of an IT2 consequent set
  by exact KM on a fine grid, cached.
* :mod:`~t2biped.fuzzy.preset`: presets as data (TOML/JSON/dict), schema
  and validation; shipped presets in ``t2biped/fuzzy/presets/``.
* :mod:`~t2biped.fuzzy.system`: :class:`T2FLC` and :class:`T1FLC`.
* :mod:`~t2biped.fuzzy.bench`: timing against pyit2fls (optional dependency).

Example::

    from t2biped.fuzzy import T2FLC
    flc = T2FLC.from_preset("paper")
    y_trunk = flc(0.08, 0.10)          # metres
"""

from t2biped.fuzzy.centroid import centroid_interval
from t2biped.fuzzy.preset import (
    FuzzyPreset,
    Variable,
    available_presets,
    load_preset,
    preset_from_dict,
    preset_to_toml,
    write_preset,
)
from t2biped.fuzzy.sets import GaussianSet, IT2GaussianUncertMean
from t2biped.fuzzy.t1flc import T1FLC
from t2biped.fuzzy.t2flc import T2FLC
from t2biped.fuzzy.type_reduction import km_cos, weighted_average

__all__ = [
    "GaussianSet",
    "IT2GaussianUncertMean",
    "km_cos",
    "weighted_average",
    "centroid_interval",
    "FuzzyPreset",
    "Variable",
    "available_presets",
    "load_preset",
    "preset_to_toml",
    "write_preset",
    "preset_from_dict",
    "T2FLC",
    "T1FLC",
]
