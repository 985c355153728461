"""Plant emulator: the AMT car of Glielmo et al. (CDC 2004) as a fast hybrid model (see docs/plant.md).

The names below are imported on first use (deliberately lazy), so that reading a scenario or the parameters
(``plant_emulator.scenario``, ``plant_emulator.param_file``) does not pay for Numba's start-up.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

__all__ = ["Plant", "PlantEvent", "PlantParams", "load_params", "Scenario", "load_scenario"]

_WHERE = {
    "Plant": ".plant",
    "PlantEvent": ".plant",
    "PlantParams": ".params",
    "load_params": ".param_file",
    "Scenario": ".scenario",
    "load_scenario": ".scenario",
}

if TYPE_CHECKING:
    from .param_file import load_params
    from .params import PlantParams
    from .plant import Plant, PlantEvent
    from .scenario import Scenario, load_scenario


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(import_module(_WHERE[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
