"""Automatic tuning of the fuzzy trunk controller (issue 13).

One concept per module:

* :mod:`~t2biped.tuning.params`: :class:`ParamSpace`, the flat vector theta
  <-> :class:`~t2biped.fuzzy.FuzzyPreset` mapping with bounds.
* :mod:`~t2biped.tuning.objective`: :func:`evaluate` (tip rate, mean MZSM)
  of a theta in closed loop, the lexicographic scalar :func:`score` and the
  picklable :class:`Objective`.
* :mod:`~t2biped.tuning.optimizer`: :func:`optimize`, differential
  evolution (scipy) with a fixed budget, determinism, progress and a
  checkpoint to stop and resume.
* :mod:`~t2biped.tuning.parallel`: map callables (joblib, Dask) to evaluate
  a generation in parallel.
* :mod:`~t2biped.tuning.provenance`: write a tuned preset as TOML with a
  ``[provenance]`` table, byte-for-byte reproducible.

Modules are imported on use: ``import t2biped.tuning`` itself loads nothing
heavy.
"""
