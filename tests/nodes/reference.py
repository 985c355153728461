"""In-process references the bus runs are judged against (no bus, no threads).

``run_reference(..., quantize=, hold=)`` is tools/closed_loop.py's step ordering (measurements at t_k,
ECU once, plant over [t_k, t_k+1)) with, optionally, what the bus contract does to the exchanged
values, written here independently of the node code:
- ``quantize``: every signal goes through its DBC resolution and [min|max] (``hilbus.contract.mapping.quantize_*``);
- ``hold``: a message is refreshed only at its GenMsgCycleTime (a 10 ms message every 10th step) and
  held in between, starting from the DBC start values.
With both, the result is what a lockstep bus run must reproduce exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ecu import Ecu
from hilbus.contract import mapping
from hilbus.bus.codec import Codec
from plant_emulator import Plant
from plant_emulator.kpi import KpiRecorder, ShiftKpi, shift_kpis

DT = 1e-3


@dataclass
class Reference:
    kpis: list[ShiftKpi]
    truth: list[dict[str, Any]]  #: true states at t_0 .. t_N (row k before step k, plus the final one)


def _held(
    codec: Codec,
    node_tx: dict[str, dict[str, float]],
    held: dict[str, dict[str, float]],
    k: int,
    quantize: bool,
    hold: bool,
) -> dict[str, dict[str, float]]:
    for name, values in node_tx.items():
        period = round(codec.specs[name].cycle_time_s / DT)
        if not hold or k % period == 0:
            held[name] = codec.quantize(name, values) if quantize else dict(values)
    return held


def closed_loop(
    plant: Any, ecu: Any, n: int, *, quantize: bool, hold: bool, after_step: Any = None
) -> list[dict[str, Any]]:
    """Step ``plant`` and ``ecu`` together ``n`` times; returns the true states at t_0 .. t_n."""
    codec = Codec("PLANT")
    init = codec.initial_values()
    meas_held = {name: dict(init[name]) for name in mapping.MEASUREMENT_MESSAGES}
    cmd_held = {name: dict(init[name]) for name in mapping.COMMAND_MESSAGES}
    truth = []
    for k in range(n):
        truth.append(plant.truth())
        m = plant.measurements()
        if quantize or hold:
            m = mapping.signals_to_measurements(
                _held(codec, mapping.measurements_to_signals(m), meas_held, k, quantize, hold)
            )
        cmd, _ = ecu.step(m)
        if quantize or hold:
            cmd = mapping.signals_to_commands(
                _held(codec, mapping.commands_to_signals(cmd), cmd_held, k, quantize, hold)
            )
        plant.step(cmd, DT)
        if after_step is not None:
            after_step(plant.truth())
    truth.append(plant.truth())
    return truth


def run_reference(
    scenario: str = "launch_1_2",
    clutch: str = "new",
    *,
    quantize: bool = False,
    hold: bool = False,
    duration: float | None = None,
) -> Reference:
    """Closed loop in one process with the chosen bus effects; KPIs as tools/closed_loop.py computes them."""
    ecu = Ecu.create()
    plant = Plant.create(clutch=clutch, scenario=scenario)
    n = round((duration if duration is not None else plant.scenario.duration_s) / DT)
    rec = KpiRecorder()
    truth = closed_loop(plant, ecu, n, quantize=quantize, hold=hold, after_step=rec.record)
    return Reference(shift_kpis(rec, plant.events), truth)
