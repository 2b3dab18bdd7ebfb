"""The walk loop: the preview gait walked on a floating base, the way Figure 2 runs on the paper's step.

* :mod:`~t2biped.walk.loop`: :func:`walk_preview` (one walk, its measures) and
  :func:`preview_record` (the registry's runner: a walk as a run record);
* :mod:`~t2biped.walk._steps`: the walk's sample, step by step (sense, estimate, trunk target,
  whole-body torque, plant, fall check);
* :mod:`~t2biped.walk.sensing`: the trunk IMU, the joints' measurement, the walk's estimators
  on 14 channels, NEES/NIS;
* :mod:`~t2biped.walk.trunk`: the fuzzy trunk control on the walk (both feet's frames blended);
* :mod:`~t2biped.walk.readings`: where w enters a walk (``model``, ``torque``), model error;
* :mod:`~t2biped.walk.consistency`: ``--filter-q auto``, sigma_a chosen by the NEES;
* :mod:`~t2biped.walk.measure`: ``t2biped walk-measure``, the walk's estimation study.

Import the module you need; the package itself loads nothing.
"""
