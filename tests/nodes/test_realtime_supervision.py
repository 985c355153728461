"""Node-level receive policy with stand-in plant/ECU on the virtual bus (two threads).

Realtime (only end states judged, never the timing): the ECU node hands the controller the age of its
inputs, which grows once the plant goes silent; the plant's drivers hold the last commands, then
de-energise, both recorded as events. Lockstep with the transport model (deterministic): the plant's
watchdog holds exactly the command-loss time. Fault.E2E_ERROR: set from a burst of bad-CRC plant frames
(debounced), never from a single one."""

from __future__ import annotations

import sys
import threading

import can
import pytest

from ecu.node import E2E_SET_REJECTS, E2E_WINDOW_CYCLES
from hilbus.bus.codec import Codec, Decoded
from hilbus.bus.interface import open_bus
from hilbus.runtime.transport_model import FaultRule, TransportSpec
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import COMMAND_LOSS_S, ecu_node, run_lockstep_pair, run_realtime_pair


@pytest.fixture(autouse=True)
def quick_thread_switches():
    old = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # two realtime loops share one interpreter here
    yield
    sys.setswitchinterval(old)


def test_ecu_hands_the_input_ages_to_the_controller():
    channel = "virtual:rt-ages"
    ecu = FakeEcu()
    pb, eb = open_bus(channel), open_bus(channel)
    try:
        pr, er, pn, en = run_realtime_pair(FakePlant(), ecu, pb, eb, 300, ecu_duration_s=1.0)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pn.app.steps == 300 and er.exit_code == 0
    assert ecu.steps > 300
    # while the plant ran, the inputs were a few cycles old at most; after it stopped they only aged
    assert min(a.fast for a in ecu.ages[:100]) < 0.01
    assert ecu.ages[-1].fast > 0.3 and ecu.ages[-1].fast >= ecu.ages[-2].fast


def test_plant_holds_then_deenergises_when_the_ecu_stops():
    channel = "virtual:rt-hold"
    pb, eb = open_bus(channel), open_bus(channel)
    try:
        pr, er, pn, en = run_realtime_pair(FakePlant(), FakeEcu(), pb, eb, 900, ecu_duration_s=0.3)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0
    events = [e for e in pn.app.watchdog.events if e.detail.startswith("ECU_Actuation")]
    assert [e.kind for e in events[-2:]] == ["COMMANDS_LATE", "COMMANDS_LOST"]
    late, lost = events[-2:]
    assert lost.t - late.t > 0.0 and lost.t < 0.9  # held first, de-energised well before the end of the run
    last = pn.app.plant.last_commands
    assert last.solenoid_current == 0.0 and last.engine_torque_request == 0.0 and last.synchro_torque == 0.0


def test_in_lockstep_the_plant_holds_for_exactly_the_command_loss_time():
    """ECU_Actuation lost for 100 ms (transport model, deterministic): the drivers hold the last command
    from the DBC deadline on, de-energise at the command-loss time, and take commands again after."""
    start, length = 0.2, 0.1
    spec = TransportSpec(seed=0, delay_cycles=0, rules=(FaultRule("ECU_Actuation", bursts=((start, length),)),))
    channel = "virtual:ls-hold"
    pb, eb = open_bus(channel), open_bus(channel)
    plant = FakePlant()
    try:
        pr, er, pn, en = run_lockstep_pair(plant, FakeEcu(), pb, eb, 500, spec=spec)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == 500
    ev = {e.kind: e.t for e in pn.app.watchdog.events}
    assert all(e.detail.startswith("ECU_Actuation") for e in pn.app.watchdog.events)
    assert list(ev) == ["COMMANDS_LATE", "COMMANDS_LOST", "COMMANDS_BACK"]
    deadline = Codec("PLANT").specs["ECU_Actuation"].timeout_s
    dt = 1e-3
    # the last frame before the burst arrived at step 199 (t = 0.199 s); the commands it carried are applied
    # over [t_k, t_k+1) from receive time t_k, so an age beyond d is first seen integrating from 0.199 + d + 1 ms
    assert ev["COMMANDS_LATE"] == pytest.approx(start - dt + deadline + dt, abs=1e-9)
    assert ev["COMMANDS_LOST"] == pytest.approx(start - dt + COMMAND_LOSS_S + dt, abs=1e-9)
    assert ev["COMMANDS_BACK"] == pytest.approx(start + length, abs=1e-9)


# -- Fault.E2E_ERROR: debounced from the rejects of the plant's measurement frames -------------------
def _bad_crc_speeds(plant_codec: Codec) -> can.Message:
    good = plant_codec.encode("PLANT_Speeds", {"EngineSpeed": 1000.0})
    data = bytearray(good.data)
    data[0] ^= 0x5A  # the E2E CRC byte
    return can.Message(arbitration_id=good.arbitration_id, data=bytes(data), is_extended_id=False)


def _e2e_bits(en, bad_per_cycle: dict[int, int], n: int) -> list[int]:
    """FaultE2E in the ECU_Status the node would send at each of ``n`` computed cycles, after feeding
    ``bad_per_cycle[k]`` bad-CRC PLANT_Speeds frames before cycle k."""
    plant_codec = Codec("PLANT")
    bits = []
    for k in range(n):
        for _ in range(bad_per_cycle.get(k, 0)):
            en.supervisor.on_frame(en.endpoint.codec.decode(_bad_crc_speeds(plant_codec)), k * 1e-3)
        bits.append(int(en.app.cycle(k, k * 1e-3, en.supervisor, 1)["ECU_Status"]["FaultE2E"]))
    return bits


def _ecu_node(channel: str):
    return ecu_node(open_bus(channel), FakeEcu())


def test_e2e_fault_is_debounced_set_by_a_burst_and_cleared_after_ten_clean_cycles():
    en = _ecu_node("virtual:e2e-a")
    bits = _e2e_bits(en, {5: 3}, 30)
    en.endpoint.bus.shutdown()
    assert en.supervisor.counts["PLANT_Speeds"].rejected["crc"] == 3
    w = E2E_WINDOW_CYCLES
    assert bits[:5] == [0] * 5  # three rejects in one cycle set it at once, ...
    assert bits[5 : 5 + w] == [1] * w  # ... it holds while they are in the window, ...
    assert bits[5 + w :] == [0] * (25 - w)  # ... and clears on the w-th clean cycle after the burst


def test_e2e_fault_counts_rejects_within_the_window_only():
    en = _ecu_node("virtual:e2e-b")
    spread = _e2e_bits(en, {0: 1, 6: 1, 12: 1, 18: 1}, 30)  # never 3 within 10 cycles
    en.endpoint.bus.shutdown()
    assert not any(spread)
    en = _ecu_node("virtual:e2e-c")
    close = _e2e_bits(en, {0: 1, 4: 1, 8: 1}, 30)
    en.endpoint.bus.shutdown()
    assert close.index(1) == 8


def test_an_odd_duplicate_is_no_e2e_error_a_frozen_stream_is():
    """A duplicate now and then (a lockstep resend that reached the codec, the transport model's duplicates)
    is one REPEATED in the E2E window: tolerated, no fault. The same frame over and over (a frozen sender,
    a replay) makes the message INVALID: FaultE2E while it lasts, cleared once fresh frames validate it."""
    en = _ecu_node("virtual:e2e-d")
    plant = Codec("PLANT")
    bits = []
    for k in range(40):
        frame = plant.encode("PLANT_Speeds", {"EngineSpeed": 1000.0})
        for _ in range(2 if k % 10 == 5 else 1):
            en.supervisor.on_frame(en.endpoint.codec.decode(frame), k * 1e-3)
        bits.append(int(en.app.cycle(k, k * 1e-3, en.supervisor, 1)["ECU_Status"]["FaultE2E"]))
    assert en.supervisor.counts["PLANT_Speeds"].rejected["counter_repeat"] == 4 and not any(bits)
    frozen = plant.encode("PLANT_Speeds", {"EngineSpeed": 1000.0})
    for k in range(40, 60):
        for _ in range(4 if k < 50 else 0):
            en.supervisor.on_frame(en.endpoint.codec.decode(frozen), k * 1e-3)
        if k >= 50:  # fresh frames again
            en.supervisor.on_frame(en.endpoint.codec.decode(plant.encode("PLANT_Speeds", {})), k * 1e-3)
        bits.append(int(en.app.cycle(k, k * 1e-3, en.supervisor, 1)["ECU_Status"]["FaultE2E"]))
    en.endpoint.bus.shutdown()
    # the first copy is new, the 2nd and 3rd repeats make it INVALID; the 3rd fresh frame in a row validates it
    assert bits[40:50] == [1] * 10 and bits[50:52] == [1, 1] and not any(bits[52:])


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
