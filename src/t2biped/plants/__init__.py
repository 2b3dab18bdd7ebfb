"""True dynamics behind one interface: :class:`Plant` (see :mod:`.plant`).

``rigid`` is the paper's welded stance foot (:class:`RigidPlant`);
``mujoco`` a contact simulation (:class:`.mujoco.MujocoPlant`, imported on
demand: ``from t2biped.plants.mujoco import MujocoPlant``); :mod:`.bench`
times one against the other.
"""

from .plant import Plant, PlantStep
from .rigid import RigidPlant

PLANTS = ("rigid", "mujoco")

__all__ = ["Plant", "PlantStep", "RigidPlant", "PLANTS"]
