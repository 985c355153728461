"""Realtime mode, node-level receive policy (stand-in plant/ECU on the virtual bus, two threads):
the ECU flags Fault.RX_TIMEOUT once the plant goes silent; the plant holds the last commands for the
deadline and then de-energises, recorded as an event. Only the end state is judged, never the timing."""

from __future__ import annotations

import sys
import threading

import pytest
from fakes import FakeEcu, FakePlant

from ecu.node import EcuNode
from hilbus.bus import open_bus
from hilbus.codec import Codec, Decoded
from hilbus.nodeio import NodeIO
from hilbus.signals import Fault
from plant_emulator.node import PlantNode, TruthRecorder


@pytest.fixture(autouse=True)
def quick_thread_switches():
    old = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # two spinning realtime loops share one interpreter here
    yield
    sys.setswitchinterval(old)


class FakeEcuWithFaultInput(FakeEcu):
    """A controller that takes the receive faults (the node passes them when ``step`` accepts them)."""

    def __init__(self) -> None:
        super().__init__()
        self.rx_faults: list[Fault] = []

    def step(self, m, rx_faults: Fault = Fault.NONE):
        self.rx_faults.append(rx_faults)
        return super().step(m)


def _pair(channel: str, ecu=None):
    pn = PlantNode(
        NodeIO(open_bus(channel), Codec("PLANT")),
        FakePlant(),
        recorder=TruthRecorder(None, True),
        out=lambda s: None,
    )
    en = EcuNode(NodeIO(open_bus(channel), Codec("ECU")), ecu or FakeEcu(), out=lambda s: None)
    return pn, en


def test_ecu_sets_rx_timeout_when_the_plant_stops():
    pn, en = _pair("virtual:rt-a")
    monitor = open_bus("virtual:rt-a")
    status_codec = Codec("PLANT")  # the plant is a receiver of ECU_Status
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("r", en.run_realtime(duration_s=1.2)))
    th.start()
    pr = pn.run_realtime(400)
    th.join()
    faults = []
    while (msg := monitor.recv(timeout=0)) is not None:
        d = status_codec.decode(msg)
        if isinstance(d, Decoded) and d.name == "ECU_Status":
            faults.append(d.signals["FaultRxTimeout"])
    for bus in (pn.io.bus, en.io.bus, monitor):
        bus.shutdown()
    assert pr.exit_code == 0 and pr.steps == 400
    assert box["r"].exit_code == 0 and len(faults) > 50
    assert 0 in faults[:10] and faults[-1] == 1  # healthy while the plant ran, then timed out
    assert en.supervisor.counts["PLANT_Speeds"].timeouts >= 1


def test_ecu_hands_the_receive_fault_to_a_controller_that_takes_it():
    ecu = FakeEcuWithFaultInput()
    pn, en = _pair("virtual:rt-c", ecu)
    th = threading.Thread(target=lambda: en.run_realtime(duration_s=0.8))
    th.start()
    pn.run_realtime(300)
    th.join()
    for bus in (pn.io.bus, en.io.bus):
        bus.shutdown()
    assert ecu.rx_faults[0] == Fault.NONE and ecu.rx_faults[-1] == Fault.RX_TIMEOUT


def test_plant_holds_then_deenergises_when_the_ecu_stops():
    pn, en = _pair("virtual:rt-b")
    th = threading.Thread(target=lambda: en.run_realtime(duration_s=0.3))
    th.start()
    pr = pn.run_realtime(900)
    th.join()
    for bus in (pn.io.bus, en.io.bus):
        bus.shutdown()
    assert pr.exit_code == 0
    assert pn.events and pn.events[-1].kind == "ECU_TIMEOUT"
    last = pn.plant.last_commands
    assert last.solenoid_current == 0.0 and last.engine_torque_request == 0.0 and last.synchro_torque == 0.0
    assert pn.events[-1].t < 0.9  # de-energised well before the end of the run
