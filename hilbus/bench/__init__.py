"""The in-process bench: a plant model and a controller closed in one process on the base cycle, no bus.

``Bench(plant, controller, sensors=, link=, inputs=, observers=)`` runs the loop of
:mod:`hilbus.bench.loop`; the hooks are in :mod:`hilbus.bench.hooks`, the DBC's effects in
:mod:`hilbus.bench.link`, lost inputs in :mod:`hilbus.bench.inputs`, a plant
starved of CPU in :mod:`hilbus.bench.pauses`. Every in-process closed loop of the
project (``amt_hil.closed_loop``, the demo, the benchmarks, the test references) runs through it.
"""

from hilbus.bench.hooks import InputModel, Link, Observer, SensorModel, Step
from hilbus.bench.inputs import HoldOnLoss
from hilbus.bench.link import DbcCodec, DbcLink
from hilbus.bench.loop import Bench, cycles
from hilbus.bench.pauses import PauseProfile, PausingPlant

__all__ = [
    "Bench",
    "DbcCodec",
    "DbcLink",
    "HoldOnLoss",
    "InputModel",
    "Link",
    "Observer",
    "PauseProfile",
    "PausingPlant",
    "SensorModel",
    "Step",
    "cycles",
]
