"""Run an ECU node and a plant node in one process: the ECU in a thread, the plant in the caller."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import can

from ecu.node import EcuNode
from hilbus.bus.codec import Codec
from hilbus.runtime.endpoint import NodeIO
from plant_emulator.node import PlantNode, TruthRecorder


class LossyBus:
    """A bus handle that silently drops every ``every``-th frame it is asked to send (deterministic)."""

    def __init__(self, bus: can.BusABC, every: int) -> None:
        self.bus, self.every, self.n, self.dropped = bus, every, 0, 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.n += 1
        if self.n % self.every == 0:
            self.dropped += 1
            return
        self.bus.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.bus.recv(timeout)

    def shutdown(self) -> None:
        self.bus.shutdown()


def run_lockstep_pair(
    plant: Any,
    ecu: Any,
    plant_bus: Any,
    ecu_bus: Any,
    n_steps: int,
    *,
    csv_path: Path | None = None,
    log: Any = None,
    timeout_s: float = 20.0,
    retransmit_s: float = 0.05,
) -> tuple[Any, Any, PlantNode, EcuNode]:
    """Lockstep run of ``n_steps``; returns (plant result, ecu result, plant node, ecu node)."""
    recorder = TruthRecorder(csv_path, realtime=False)
    pn = PlantNode(NodeIO(plant_bus, Codec("PLANT"), log), plant, recorder=recorder, out=lambda s: None)
    en = EcuNode(NodeIO(ecu_bus, Codec("ECU")), ecu, out=lambda s: None)
    stop = threading.Event()
    box: dict[str, Any] = {}
    th = threading.Thread(target=lambda: box.setdefault("r", en.run_lockstep(stop, timeout_s=timeout_s)))
    th.start()
    try:
        pr = pn.run_lockstep(n_steps, timeout_s=timeout_s, retransmit_s=retransmit_s)
    finally:
        stop.set()
        th.join(timeout=10)
        recorder.close()
    return pr, box["r"], pn, en
