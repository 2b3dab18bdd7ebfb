"""What every gait is and what every gait's plan carries: :class:`Gait` -> :class:`Plan`, its :class:`Phase` s.

A *gait* turns a robot (:class:`~t2biped.robot.params.BipedParams`) into a
*plan*: the joint references of every sample and what the feet do. The
loop, the metrics and the records read only the fields below, so a gait
with double support needs no change to them.

The plan's fields (N samples)
-----------------------------
* ``t`` (N,) s, increasing; ``q``, ``qd``, ``qdd`` (N, 6) rad, rad/s,
  rad/s^2 in the stance-rooted model's coordinates
  (:func:`t2biped.robot.model.stance_model`: [stance ankle, knee, hip,
  swing hip, knee, ankle]) of the foot that carries the *stance* label at
  that sample;
* ``contacts`` (N, 2) bool: [stance-labelled, swing-labelled] foot planned
  on the floor (flat);
* ``support`` (N, 2) [x_min, x_max] m: the support polygon (sagittal: an
  interval), the hull of the soles in contact, in the plan's *support
  frame*, whose x axis is the floor's and whose origin is the stance
  ankle's ground point minus :attr:`Plan.support_origin`; that is, a point
  the stance model's forward kinematics puts at x lies at
  x + support_origin[k] in the support frame;
* ``phase`` (N,) str: ``"single"`` (one foot down), ``"double"`` (both, the
  support passing from the stance-labelled to the swing-labelled foot) or
  ``"stand"`` (both, standing);
* ``exchange`` (N,) bool: the support passed to the other foot just before
  this sample (its first sample in the new labels: q jumps there, by the
  relabelling, while the robot does not move).

Sample-held phases
------------------
:meth:`Plan.phases` cuts the samples into maximal runs of equal
(``phase``, ``contacts``) with no exchange inside (an exchange starts a
new phase: the feet swapped labels). A phase covering samples
start .. stop - 1 holds over [t[start], t[stop]); the last one over
[t[start], t[N - 1]], the plan's final sample included. So the phases
tile [t[0], t[N - 1]] with no gap and no overlap.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..robot.params import BipedParams

__all__ = ["Phase", "Plan", "Gait", "PHASE_KINDS", "phases_of", "sole_hull"]

#: The values of ``Plan.phase``.
PHASE_KINDS: tuple[str, ...] = ("single", "double", "stand")


@dataclass(frozen=True)
class Phase:
    """One phase of a plan: the feet in contact over [t0, t1) (the last phase: [t0, t1])."""

    t0: float
    """Start (s): the time of its first sample."""
    t1: float
    """End (s): the next phase's t0, or the plan's last time."""
    kind: str
    """One of :data:`PHASE_KINDS`."""
    contacts: tuple[bool, bool]
    """[stance-labelled, swing-labelled] foot on the floor."""
    start: int
    """First sample."""
    stop: int
    """One past its last sample."""

    @property
    def duration(self) -> float:
        """t1 - t0 (s)."""
        return self.t1 - self.t0


def phases_of(t: np.ndarray, phase: np.ndarray, contacts: np.ndarray, exchange: np.ndarray) -> list[Phase]:
    """The sample-held phases of per-sample arrays (module docstring): a new phase where
    ``phase`` or ``contacts`` change or an ``exchange`` is flagged."""
    t, phase = np.asarray(t, float), np.asarray(phase)
    contacts, exchange = np.asarray(contacts, bool), np.asarray(exchange, bool)
    n = t.shape[0]
    if n == 0 or phase.shape != (n,) or contacts.shape != (n, 2) or exchange.shape != (n,):
        raise ParameterError(f"a plan needs N >= 1 samples with phase (N,), contacts (N, 2) and exchange (N,); "
                             f"got t {t.shape}, phase {phase.shape}, contacts {contacts.shape}, "
                             f"exchange {exchange.shape}")
    changed = (phase[1:] != phase[:-1]) | (contacts[1:] != contacts[:-1]).any(axis=1) | exchange[1:]
    starts = np.concatenate([[0], 1 + np.flatnonzero(changed)])
    stops = np.concatenate([starts[1:], [n]])
    return [Phase(t0=float(t[a]), t1=float(t[b] if b < n else t[n - 1]), kind=str(phase[a]),
                  contacts=(bool(contacts[a, 0]), bool(contacts[a, 1])), start=int(a), stop=int(b))
            for a, b in zip(starts, stops)]


def sole_hull(ankle_x: np.ndarray, other_x: np.ndarray | None, other_down: np.ndarray | None,
              params: BipedParams) -> np.ndarray:
    """(N, 2) [x_min, x_max] (m) of the soles on the floor, each sole spanning
    [ankle x - heel_length, ankle x + toe_length]: the one under ``ankle_x`` (N,), joined
    where ``other_down`` (N,) bool by the one under ``other_x`` (N,). ``other_x`` None: the
    first sole alone."""
    ankle_x = np.asarray(ankle_x, float)
    if other_x is None:
        return np.stack([ankle_x - params.heel_length, ankle_x + params.toe_length], axis=1)
    down = np.asarray(other_down, bool)
    lo = np.where(down, np.minimum(ankle_x, other_x), ankle_x) - params.heel_length
    hi = np.where(down, np.maximum(ankle_x, other_x), ankle_x) + params.toe_length
    return np.stack([lo, hi], axis=1)


class Plan:
    """The fields every gait's plan carries (module docstring), and the phases made from them.

    A base of the plan dataclasses (:class:`t2biped.gaits.paper_step.GaitPlan`,
    :class:`t2biped.gaits.preview.PreviewPlan`); it holds no field itself.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    contacts: np.ndarray
    support: np.ndarray
    phase: np.ndarray
    exchange: np.ndarray

    @property
    def support_origin(self) -> np.ndarray:
        """(N,) x (m) of the stance model's origin (the stance ankle's ground point) in the
        support frame; zeros where the support is in the stance frame itself."""
        return np.zeros(self.t.shape[0])

    @property
    def difference_step(self) -> float:
        """Spacing (s) of the grid on which the plan differentiates anything numerically
        (second-order differences); 0.0 where q, qd, qdd are analytic."""
        return 0.0

    def phases(self) -> list[Phase]:
        """The plan's phases, tiling [t[0], t[N - 1]] (:func:`phases_of`)."""
        return phases_of(self.t, self.phase, self.contacts, self.exchange)


class Gait(abc.ABC):
    """A gait: its own settings, and the plan they give for a robot.

    A subclass sets :attr:`name` (its registry name,
    :data:`t2biped.loop.registry.GAIT_KINDS`) and :attr:`settings_type`,
    takes an instance of that settings class, and implements :meth:`plan`.
    """

    name: ClassVar[str]
    settings_type: ClassVar[type]

    def __init__(self, settings: Any = None) -> None:
        settings = self.settings_type() if settings is None else settings
        if not isinstance(settings, self.settings_type):
            raise ParameterError(f"{type(self).__name__} takes a {self.settings_type.__name__}, "
                                 f"got {type(settings).__name__}")
        self.settings = settings

    @classmethod
    @abc.abstractmethod
    def from_config(cls, config: Any) -> "Gait":
        """The gait a :class:`~t2biped.loop.config.SimConfig` asks for."""

    @abc.abstractmethod
    def plan(self, params: BipedParams) -> Plan:
        """The plan for the robot ``params`` (SI units; frames in the module docstring);
        a subclass passes ``params`` through :meth:`robot` first."""

    @staticmethod
    def robot(params: Any) -> BipedParams:
        """``params`` if it is a :class:`~t2biped.robot.params.BipedParams`, else ParameterError."""
        if not isinstance(params, BipedParams):
            raise ParameterError(f"a gait plans for a BipedParams, got {type(params).__name__}")
        return params

    def zmp_in_support(self, plan: Plan) -> np.ndarray:
        """(N,) bool: the samples at which this gait promises the planned multibody ZMP
        (:func:`t2biped.robot.zmp.zmp` of q, qd, qdd) inside ``plan.support``. None by default."""
        return np.zeros(plan.t.shape[0], dtype=bool)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.settings!r})"
