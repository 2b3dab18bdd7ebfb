"""Model uncertainty: a randomly perturbed plant, drawn from a run's seed.

The controller and the estimators are designed on the nominal
:class:`~t2biped.robot.params.BipedParams`; the *plant* can be given parameters
that differ from them, as a real robot's do. :func:`perturb_params` draws
one such plant; :func:`plant_params_for_seed` draws it from a run's seed on
a stream of its own, so that the same seed always gives the same plant and
the loop's noise and filter streams are untouched.

Perturbation (relative half-width e = ``model_error``, 0 <= e < 1)
------------------------------------------------------------------
For each link type L in (trunk, thigh, shank, foot) and each of its three
inertial quantities q in (mass, inertia, CoM position), one factor

    f_{L,q} = 1 + e (2 u_{L,q} - 1),   u_{L,q} ~ U[0, 1)  i.i.d.,

so f lies in [1 - e, 1 + e), and the plant's quantity is f times the
nominal one:

* mass: ``<L>_mass``; inertia: ``<L>_inertia`` (pitch, about the link CoM);
* CoM position: ``trunk/thigh/shank_com_fraction`` (the CoM's distance
  from the link's proximal joint as a fraction of its length), and for the
  foot ``foot_com_x`` (the CoM's x ahead of the ankle axis). A fraction is
  clipped to [0, 1] and ``foot_com_x`` to the sole [-heel_length,
  toe_length] (the values BipedParams accepts). With Table 1's mid-link
  CoMs (0.5) and the default 0.02 m foot CoM no clipping ever happens for
  e < 1.

BipedParams describes one leg for both, so both thighs (shanks, feet) get
the same factor: the perturbed robot stays left-right symmetric.

Order of draws: exactly one call ``rng.random(12)``, read row-major as a
(4, 3) array, rows (trunk, thigh, shank, foot), columns (mass, inertia,
CoM). It is made whatever ``e`` is, so one seed gives the same u at every
model error (common random numbers across a sweep of e: the plant moves
along one ray as e grows), and ``e = 0`` gives factors exactly 1.0, hence
parameters equal to the nominal ones.

Payload (kg, >= 0)
------------------
A point mass p at the (perturbed) trunk CoM, rigidly attached:

* trunk mass m_t -> m_t + p;
* trunk CoM unchanged (the payload sits on it: (m_t c + p c) / (m_t + p) = c);
* trunk pitch inertia about its CoM unchanged (a point mass at distance 0
  adds p * 0^2);

so the whole robot's mass grows by p and its CoM moves toward the trunk
CoM. The payload is applied after the factors (it is not itself scaled).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from .params import BipedParams

__all__ = ["perturb_params", "plant_params_for_seed", "perturbation_factors", "LINKS", "QUANTITIES",
           "PLANT_STREAM", "N_STREAMS"]

#: Link types, the rows of the factor table (order of the draws).
LINKS: tuple[str, ...] = ("trunk", "thigh", "shank", "foot")
#: Quantities per link, the columns of the factor table.
QUANTITIES: tuple[str, ...] = ("mass", "inertia", "com")
#: Index of the plant stream among ``SeedSequence(seed).spawn(N_STREAMS)``:
#: 0 and 1 are the loop's noise and filter streams (:mod:`t2biped.sim`).
PLANT_STREAM: int = 2
N_STREAMS: int = 3

_COM_FIELD = {"trunk": "trunk_com_fraction", "thigh": "thigh_com_fraction",
              "shank": "shank_com_fraction", "foot": "foot_com_x"}


def _check_model_error(model_error: float) -> float:
    if isinstance(model_error, bool) or not isinstance(model_error, (int, float, np.floating, np.integer)):
        raise ParameterError(f"model_error must be a number in [0, 1), got {model_error!r}")
    e = float(model_error)
    if not (math.isfinite(e) and 0.0 <= e < 1.0):
        raise ParameterError(f"model_error must lie in [0, 1) (relative half-width), got {model_error!r}")
    return e


def _check_payload(payload: float) -> float:
    if isinstance(payload, bool) or not isinstance(payload, (int, float, np.floating, np.integer)):
        raise ParameterError(f"payload must be a mass in kg >= 0, got {payload!r}")
    p = float(payload)
    if not (math.isfinite(p) and p >= 0.0):
        raise ParameterError(f"payload must be a finite mass in kg >= 0, got {payload!r}")
    return p


def perturbation_factors(model_error: float, rng: np.random.Generator) -> np.ndarray:
    """The (4, 3) factor table f = 1 + e (2 u - 1), rows :data:`LINKS`,
    columns :data:`QUANTITIES`; draws ``rng.random(12)`` (see module doc)."""
    e = _check_model_error(model_error)
    if not isinstance(rng, np.random.Generator):
        raise ParameterError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    u = rng.random(len(LINKS) * len(QUANTITIES)).reshape(len(LINKS), len(QUANTITIES))
    return 1.0 + e * (2.0 * u - 1.0)


def perturb_params(params: BipedParams, model_error: float, rng: np.random.Generator,
                   payload: float = 0.0) -> BipedParams:
    """A plant drawn around ``params``: masses, inertias and CoM positions of
    every link scaled by independent factors in [1 - e, 1 + e), plus a
    ``payload`` (kg) at the trunk CoM. See the module docstring for the
    factors, the clipping, the order of the draws and the payload.

    Parameters
    ----------
    params:
        Nominal parameters (what the controller and estimators use).
    model_error:
        Relative half-width e of the factors, 0 <= e < 1 (0.1 = +/-10 %).
    rng:
        Source of the 12 uniforms (one ``rng.random(12)`` call, always).
    payload:
        Extra mass on the trunk at its CoM (kg, >= 0).

    Returns
    -------
    BipedParams
        Validated; equal to ``params`` when e = 0 and payload = 0.

    Raises
    ------
    ParameterError
        ``model_error`` outside [0, 1), a negative or non-finite payload, or
        ``params`` / ``rng`` of the wrong type.
    """
    if not isinstance(params, BipedParams):
        raise ParameterError(f"params must be a BipedParams, got {type(params).__name__}")
    p_mass = _check_payload(payload)
    f = perturbation_factors(model_error, rng)
    changes: dict[str, float] = {}
    for i, link in enumerate(LINKS):
        changes[f"{link}_mass"] = getattr(params, f"{link}_mass") * f[i, 0]
        changes[f"{link}_inertia"] = getattr(params, f"{link}_inertia") * f[i, 1]
        com_field = _COM_FIELD[link]
        com = getattr(params, com_field) * f[i, 2]
        if link == "foot":
            com = min(max(com, -params.heel_length), params.toe_length)
        else:
            com = min(max(com, 0.0), 1.0)
        changes[com_field] = com
    changes["trunk_mass"] = changes["trunk_mass"] + p_mass
    return params.replace(**{k: float(v) for k, v in changes.items()})


def plant_params_for_seed(params: BipedParams, model_error: float, payload: float, seed: int) -> BipedParams:
    """The plant of run ``seed``: :func:`perturb_params` on the generator of
    ``np.random.SeedSequence(seed).spawn(3)[2]``.

    :mod:`t2biped.sim` draws a run's noise and filter streams from
    ``SeedSequence(seed).spawn(2)``. SeedSequence children are deterministic
    by index (child i has ``spawn_key = (i,)``), so ``spawn(3)[:2]`` are those
    same two streams and child 2 is a third, independent stream for the
    plant: perturbing the plant changes no noise sample (tested).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    child = np.random.SeedSequence(int(seed)).spawn(N_STREAMS)[PLANT_STREAM]
    return perturb_params(params, model_error, np.random.default_rng(child), payload)
