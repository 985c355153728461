"""Plant emulator: the AMT car of Glielmo et al. (CDC 2004) as a fast hybrid model (see docs/plant.md)."""

from .params import PlantParams, load_params
from .plant import Plant, PlantEvent
from .scenario import Scenario, load_scenario

__all__ = ["Plant", "PlantEvent", "PlantParams", "load_params", "Scenario", "load_scenario"]
