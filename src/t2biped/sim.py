"""The closed loop of the paper's Figure 2, one single-support step, for a
batch of runs in lockstep: the public names (the loop itself is
:mod:`t2biped.loop`, its stages :mod:`t2biped.loop.stages`).

Sample k (T = 0.025 s, k = 0 .. N-1), for every run of the batch at once:

1. measurement y(k) = x(k) + v(k)
2. estimator update with y(k) -> x^(k|k) (without an estimator the
   controllers read y(k) itself)
3. "predictable" trunk control: the estimator's prediction of the next
   sample from the newest estimate, x^-(k+1) = f(x^(k|k), tau(k-1)) (the
   torque still held; without an estimator, y(k)) -> hip and swing-ankle
   x by FK -> fuzzy controller -> trunk-centroid target -> IK box: the
   trunk lean about the planned hip of that sample
4. joint reference at k: the planned legs with that lean; joint controller
   (computed torque, eq. 33, or PID) on x^(k|k) -> tau(k)
5. plant (:mod:`t2biped.plants`): hold tau(k) (plus the torque disturbance
   under the ``torque`` reading) over T -> x(k+1), and the true joint
   acceleration at the start of the hold, from which the true ZMP and the
   margin of sample k; the believed ZMP from x^(k|k) and ABA at the belief,
   recorded apart
6. estimator time update with tau(k) -> a priori x^-(k+1|k) (row k+1 of
   ``x_prior``; without an estimator that row holds y(k))
7. under the ``state`` reading, w(k) is added to x(k+1)

This is DESIGN.md's data flow; the look-ahead in step 3 is a mean-only
evaluation of the estimator's process model, so the filter's own time
update (step 6) uses the torque actually applied.

Where the process noise enters (``SimConfig.process_noise_on``), the paper
being ambiguous:

* ``model`` (default; the paper's text on Figure 3, "the true trajectories
  here in the simulations are determined in advance"): the plant is
  deterministic, w exists only as the estimators' Q; v reaches the loop.
* ``state`` (the paper's x(k+1) = f(x(k), tau(k)) + w(k) read literally):
  w(k) is added to the true state after every hold.
* ``torque`` (a physical disturbance): a random joint torque held over each
  sample, so the state moves only as the dynamics let it; the estimators'
  Q is the covariance this induces over T (:func:`torque_noise`).

A tipping foot is a fall. The plant's ZMP is computed from the true state
and the plant's acceleration; wherever it leaves the sole the flat-foot
assumption of the welded plant fails, and on a contact plant the foot
rotates about its edge (measured in DESIGN.md). ``summarize`` reports
``tipped``, ``first_tip_sample`` and, on the rigid plant, ``fell`` = tipped
or a physical fall (a vertical ground reaction <= 0). A physical fall
stops the run cleanly; its record is kept up to and including the sample
whose hold ended in the fall.

Noise is drawn up front from the run's seed, so every configuration sees
the same w and v for the same seed (common random numbers), and the true
ZMP is never computed from anything but the true state.
"""

from __future__ import annotations

from .loop.build import make_batch_estimator, make_estimator, make_flc, torque_noise
from .loop.config import NOISE_LEVELS, SimConfig, parse_noise
from .loop.estimators import batch_call as _batch_call  # noqa: F401  (the tests' handle on it)
from .loop.lockstep import simulate, simulate_many, simulate_runs
from .loop.stages import believed_zmp, flat_foot_zmp
from .records.metrics import run_metrics, summarize

__all__ = ["SimConfig", "simulate", "simulate_many", "simulate_runs", "summarize", "run_metrics", "parse_noise",
           "torque_noise", "make_estimator", "make_batch_estimator", "make_flc", "believed_zmp", "flat_foot_zmp",
           "NOISE_LEVELS"]
