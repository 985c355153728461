"""In-process references the bus runs are judged against (no bus, no threads), on :class:`hilbus.bench.Bench`.

``run_reference(..., quantize=, hold=)`` is the bench's step ordering (measurements at t_k, ECU once, plant
over [t_k, t_k+1)) with, optionally, what the bus contract does to the exchanged values
(:class:`hilbus.bench.DbcLink`), which is written independently of the node code:
- ``quantize``: every signal goes through its DBC resolution and [min|max] (``Codec.quantize``);
- ``hold``: a message is refreshed only at its GenMsgCycleTime (a 10 ms message every 10th step) and
  held in between, starting from the DBC start values.
With both, the result is what a lockstep bus run must reproduce exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ecu import Ecu
from hilbus.bench import Bench, DbcLink, Step, cycles
from hilbus.bus.codec import Codec
from hilbus.contract.protocols import Controller, PlantModel
from plant_emulator import Plant
from plant_emulator.kpi import KpiRecorder, ShiftKpi, shift_kpis


@dataclass
class Reference:
    kpis: list[ShiftKpi]
    truth: list[Mapping[str, Any]]  #: true states at t_0 .. t_N (row k before step k, plus the final one)


def closed_loop(
    plant: PlantModel,
    ecu: Controller,
    n: int,
    *,
    quantize: bool,
    hold: bool,
    after_step: Callable[[Mapping[str, Any]], None] | None = None,
) -> list[Mapping[str, Any]]:
    """Step ``plant`` and ``ecu`` together ``n`` times; returns the true states at t_0 .. t_n."""
    link = DbcLink(Codec("PLANT"), quantize=quantize, hold=hold) if quantize or hold else None
    truth = [plant.truth()]

    def observe(step: Step) -> None:
        truth.append(step.truth())
        if after_step is not None:
            after_step(truth[-1])

    Bench(plant, ecu, link=link, observers=[observe]).run(n)
    return truth


def run_reference(
    scenario: str = "launch_1_2",
    clutch: str = "new",
    *,
    quantize: bool = False,
    hold: bool = False,
    duration: float | None = None,
) -> Reference:
    """Closed loop in one process with the chosen bus effects; KPIs as ``amt_hil.closed_loop`` computes them."""
    ecu = Ecu.create()
    plant = Plant.create(clutch=clutch, scenario=scenario)
    n = cycles(duration if duration is not None else plant.scenario.duration_s)
    rec = KpiRecorder()
    truth = closed_loop(plant, ecu, n, quantize=quantize, hold=hold, after_step=rec.record)
    return Reference(shift_kpis(rec, plant.events), truth)
