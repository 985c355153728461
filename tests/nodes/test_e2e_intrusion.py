"""Issue 11 on the node runtime: frames on a node's own id that it did not send are flagged (not taken for
echoes), two nodes with different DBCs refuse each other with one line instead of waiting, and a spoof
stream with a valid CRC and a fixed counter on ECU_Actuation is not obeyed by the plant and is reported by
both nodes."""

from __future__ import annotations

import threading
import time
from collections import deque
from pathlib import Path

import can
import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.dbc import DEFAULT_DBC
from hilbus.bus.interface import open_bus
from hilbus.bus.secoc import new_key_hex
from hilbus.contract.messages import ACTUATION
from hilbus.runtime.endpoint import Endpoint
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import in_background, run_lockstep_pair, run_realtime_pair

SPOOF_A = 2.0  #: the intruder's solenoid current [A]; the FakeEcu commands 0.2 A per gear (<= 1 A)


class LoopbackBus(can.BusABC):
    """A bus that hands every frame sent back to its own receiver, as udp_multicast does on Linux."""

    def __init__(self) -> None:
        self.queue: deque[can.Message] = deque()
        super().__init__(channel="loopback")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.queue.append(can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data), is_extended_id=False))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self.queue.popleft() if self.queue else None), False


def test_own_echoes_are_told_from_foreign_frames_on_own_ids():
    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    intruder = Codec("PLANT")  # a second sender with the same DBC: valid CRC, its own counter
    for k in range(21):
        plant.send("PLANT_Speeds", {"EngineSpeed": 800.0})
        if k == 10:  # a second sender with the same DBC: valid CRC, its own counter, other bytes
            bus.queue.append(intruder.encode("PLANT_Speeds", {"EngineSpeed": 5000.0}))
        assert plant.drain() == []  # neither an echo nor a foreign frame is ever passed on as data
    assert plant.counts.echoes == 21 and plant.counts.foreign == {"PLANT_Speeds": 1}
    assert any("foreign frames on own ids" in line for line in plant.tx_lines())
    bus.shutdown()


def _moved_actuation(tmp_path: Path) -> Path:
    """The contract with ECU_Actuation moved from 0x110 to 0x111: a valid DBC, another contract."""
    text = DEFAULT_DBC.read_text().replace("BO_ 272 ", "BO_ 273 ").replace("SG_ 272 ", "SG_ 273 ")
    path = tmp_path / "moved.dbc"
    path.write_text(text)
    return path


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_nodes_with_different_dbcs_refuse_each_other_instead_of_waiting(tmp_path, mode, quick_thread_switches):
    """Issue 11: ECU_Actuation at 0x111 on one side made lockstep wait for ever. Now both nodes end with
    exit 2 and a one-line reason naming the mismatch, long before their peer timeout (20 s / 10 s)."""
    moved = _moved_actuation(tmp_path)
    channel = f"virtual:mismatch-{mode}"
    pb, eb = open_bus(channel), open_bus(channel)
    t0 = time.monotonic()
    try:
        run = run_lockstep_pair if mode == "lockstep" else run_realtime_pair
        pr, er, pn, en = run(FakePlant(), FakeEcu(), pb, eb, 2000, ecu_dbc=moved)
    finally:
        pb.shutdown(), eb.shutdown()
    assert time.monotonic() - t0 < 5.0
    for result, node in ((pr, "plant-emulator"), (er, "ecu")):
        assert result.exit_code == 2 and "\n" not in result.reason, result.reason
        assert result.reason.startswith(f"{node}: contract mismatch") and "--dbc" in result.reason
    assert str(moved) in er.reason and str(DEFAULT_DBC) in pr.reason
    assert pn.app.steps < 200  # refused at the first contract id frames (every 100 ms), not after a drive


class RecordingPlant(FakePlant):
    """FakePlant keeping every solenoid current it applied."""

    def __init__(self) -> None:
        super().__init__()
        self.currents: list[float] = []

    def step(self, c, dt: float = 1e-3) -> None:
        self.currents.append(c.solenoid_current)
        super().step(c, dt)


class RecordingEcu(FakeEcu):
    """FakeEcu keeping the E2E fault its node reported each cycle."""

    def __init__(self) -> None:
        super().__init__()
        self.e2e: list[bool] = []

    def step(self, m, ages=None, e2e_error=False, elapsed=1):
        self.e2e.append(e2e_error)
        return super().step(m, ages, e2e_error, elapsed) if ages is not None else super().step(m, e2e_error=e2e_error)


def test_a_fixed_counter_spoof_is_not_obeyed_and_both_nodes_report_it(quick_thread_switches):
    """Realtime on the virtual bus; from 0.2 s to 0.5 s an intruder sends ECU_Actuation every 0.5 ms with a
    valid CRC, a fixed counter and 2 A, but without the SecOC key. Issue 11 measured the plant applying the
    intruder's 2 A in 1312 of 1999 steps. Now: no spoofed frame is applied (each fails its MAC; E2E alone,
    on a DBC without SecOC, let one through per VALID period), the message is INVALID for most of the
    attack, the plant reports E2E_INVALID, the ECU sees foreign frames on its own id and raises its E2E
    fault, and after the attack the real commands are used again."""
    channel = "virtual:rt-spoof"
    pb, eb, ib = open_bus(channel), open_bus(channel), open_bus(channel)
    plant, ecu = RecordingPlant(), RecordingEcu()
    intruder = Codec("ECU", key=bytes.fromhex(new_key_hex()))

    def inject(stop: threading.Event) -> None:
        while not stop.is_set() and plant.k < 200:
            time.sleep(1e-3)
        layout = intruder._by_name[ACTUATION]
        while not stop.is_set() and plant.k < 500:
            layout.tx_count = 7  # the E2E counter of an authenticated message is its count mod 15
            ib.send(intruder.encode(ACTUATION, {"SolenoidCurrent": SPOOF_A, "EngineTorqueRequest": 0.0}))
            time.sleep(5e-4)

    try:
        with in_background(inject):
            pr, er, pn, en = run_realtime_pair(plant, ecu, pb, eb, 800)
    finally:
        for b in (pb, eb, ib):
            b.shutdown()
    assert pr.exit_code == 0
    kinds = [k for _, k, _ in pn.supervisor.events]
    assert "E2E_INVALID" in kinds and kinds[-1] == "E2E_VALID"  # flagged, and valid again after the attack
    assert SPOOF_A not in plant.currents  # every spoof failed its MAC
    assert pn.supervisor.counts[ACTUATION].rejected["mac"] > 100
    assert en.endpoint.counts.foreign[ACTUATION] > 100  # the ECU sees another sender on its own id
    assert any(ecu.e2e) and not any(ecu.e2e[:100])  # reported as FaultE2E; none before the attack
    assert plant.currents[-1] != SPOOF_A and plant.currents[-1] > 0.0  # the real ECU drives again
