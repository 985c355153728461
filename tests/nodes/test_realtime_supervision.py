"""Realtime mode, node-level receive policy (stand-in plant/ECU on the virtual bus, two threads):
the ECU flags Fault.RX_TIMEOUT once the plant goes silent; the plant holds the last commands for the
deadline and then de-energises, recorded as an event. Only the end state is judged, never the timing.
Fault.E2E_ERROR: set from a burst of bad-CRC plant frames (debounced), never from a single one."""

from __future__ import annotations

import sys
import threading

import can
import pytest
from fakes import FakeEcu, FakePlant
from pairs import run_lockstep_pair

from ecu.node import E2E_SET_REJECTS, E2E_WINDOW_CYCLES, EcuNode
from hilbus.bus.interface import open_bus
from hilbus.bus.codec import Codec, Decoded
from hilbus.runtime.endpoint import NodeIO
from hilbus.contract.signals import Fault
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


# -- Fault.E2E_ERROR: debounced from the rejects of the plant's measurement frames -------------------
def _bad_crc_speeds(plant_codec: Codec) -> can.Message:
    good = plant_codec.encode("PLANT_Speeds", {"EngineSpeed": 1000.0})
    data = bytearray(good.data)
    data[0] ^= 0x5A  # the E2E CRC byte
    return can.Message(arbitration_id=good.arbitration_id, data=bytes(data), is_extended_id=False)


def _e2e_bits(en: EcuNode, bad_per_cycle: dict[int, int], n: int) -> list[int]:
    """FaultE2E in the ECU_Status the node would send at each of ``n`` computed cycles, after feeding
    ``bad_per_cycle[k]`` bad-CRC PLANT_Speeds frames before cycle k."""
    plant_codec = Codec("PLANT")
    bits = []
    for k in range(n):
        for _ in range(bad_per_cycle.get(k, 0)):
            en.supervisor.on_frame(en.io.codec.decode(_bad_crc_speeds(plant_codec)), k * 1e-3)
        bits.append(int(en.compute(k * 1e-3)["ECU_Status"]["FaultE2E"]))
    return bits


def _ecu_node(channel: str) -> EcuNode:
    return EcuNode(NodeIO(open_bus(channel), Codec("ECU")), FakeEcu(), out=lambda s: None)


def test_e2e_fault_is_debounced_set_by_a_burst_and_cleared_after_ten_clean_cycles():
    en = _ecu_node("virtual:e2e-a")
    bits = _e2e_bits(en, {5: 3}, 30)
    en.io.bus.shutdown()
    assert en.supervisor.counts["PLANT_Speeds"].rejected["crc"] == 3
    w = E2E_WINDOW_CYCLES
    assert bits[:5] == [0] * 5  # three rejects in one cycle set it at once, ...
    assert bits[5:5 + w] == [1] * w  # ... it holds while they are in the window, ...
    assert bits[5 + w:] == [0] * (25 - w)  # ... and clears on the w-th clean cycle after the burst


def test_e2e_fault_counts_rejects_within_the_window_only():
    en = _ecu_node("virtual:e2e-b")
    spread = _e2e_bits(en, {0: 1, 6: 1, 12: 1, 18: 1}, 30)  # never 3 within 10 cycles
    en.io.bus.shutdown()
    assert not any(spread)
    en = _ecu_node("virtual:e2e-c")
    close = _e2e_bits(en, {0: 1, 4: 1, 8: 1}, 30)
    en.io.bus.shutdown()
    assert close.index(1) == 8


def test_repeated_counters_do_not_count_as_e2e_errors():
    """A lockstep resend repeats its frame (same counter): an expected counter_repeat, no fault."""
    en = _ecu_node("virtual:e2e-d")
    frame = Codec("PLANT").encode("PLANT_Speeds", {"EngineSpeed": 1000.0})
    bits = []
    for k in range(20):
        for _ in range(4):
            en.supervisor.on_frame(en.io.codec.decode(frame), k * 1e-3)
        bits.append(int(en.compute(k * 1e-3)["ECU_Status"]["FaultE2E"]))
    en.io.bus.shutdown()
    assert en.supervisor.counts["PLANT_Speeds"].rejected["counter_repeat"] >= 20 and not any(bits)


@pytest.mark.parametrize("burst", [1, 5])
def test_bad_crc_burst_on_the_bus_sets_fault_e2e_in_ecu_status_a_single_frame_does_not(burst):
    """Lockstep pair on the virtual bus; an intruder puts ``burst`` bad-CRC PLANT_Speeds frames on the bus
    after the 100th HIL_StepAck and reads every ECU_Status."""
    channel = f"virtual:e2e-bus-{burst}"
    intruder = open_bus(channel)
    plant_codec = Codec("PLANT")
    ack_id, status_id = plant_codec.specs["HIL_StepAck"].frame_id, plant_codec.specs["ECU_Status"].frame_id
    stop = threading.Event()
    seen: list[int] = []

    def watch():
        acks, sent = 0, False
        while not stop.is_set():
            msg = intruder.recv(timeout=0.05)
            if msg is None:
                continue
            acks += msg.arbitration_id == ack_id
            if msg.arbitration_id == status_id:
                d = plant_codec.decode(msg)
                if isinstance(d, Decoded):
                    seen.append(int(d.signals["FaultE2E"]))
            if acks >= 100 and not sent:
                for _ in range(burst):
                    intruder.send(_bad_crc_speeds(plant_codec))
                sent = True

    th = threading.Thread(target=watch)
    th.start()
    pb, eb = open_bus(channel), open_bus(channel)
    try:
        pr, _, _, en = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, 400)
    finally:
        stop.set()
        th.join()
        for bus in (pb, eb, intruder):
            bus.shutdown()
    assert pr.exit_code == 0 and len(seen) >= 30
    assert en.supervisor.counts["PLANT_Speeds"].rejected["crc"] == burst
    assert any(seen) == (burst >= E2E_SET_REJECTS) and seen[-1] == 0  # set by the burst, cleared after it
