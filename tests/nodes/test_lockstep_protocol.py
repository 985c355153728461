"""The lockstep protocol with small stand-in plant/ECU: exactly one ECU computation per step on that
step's inputs, equal to an in-process loop that applies the DBC's quantization and cycle times, and
the same result when frames are lost, garbage is injected or the bus echoes own frames."""

from __future__ import annotations

import threading
import time

import can
import pytest
from fakes import FakeEcu, FakePlant
from pairs import LossyBus, run_lockstep_pair
from reference import closed_loop

from hilbus.contract import mapping
from hilbus.bus.interface import open_bus
from hilbus.bus.codec import Codec

N = 600  # steps (0.6 s simulated): every message period occurs many times


def _virtual(name: str) -> tuple[can.BusABC, can.BusABC]:
    return open_bus(f"virtual:{name}"), open_bus(f"virtual:{name}")


def _reference(n: int = N) -> tuple[list[dict], FakeEcu]:
    ecu = FakeEcu()
    return closed_loop(FakePlant(), ecu, n, quantize=True, hold=True), ecu


def test_one_computation_per_step_on_that_steps_inputs():
    ref_truth, ref_ecu = _reference()
    pb, eb = _virtual("proto-a")
    plant, ecu = FakePlant(), FakeEcu()
    pr, er, pn, en = run_lockstep_pair(plant, ecu, pb, eb, N)
    pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == N
    assert ecu.steps == N  # exactly once per step
    assert ecu.inputs == ref_ecu.inputs  # the step's own (quantized, held) inputs, zero delay
    assert pn.recorder.rows[-1]["omega_e"] == ref_truth[-1]["omega_e"]
    assert [r["x_c"] for r in pn.recorder.rows] == [t["x_c"] for t in ref_truth]


def test_frame_loss_is_repaired_by_resending():
    ref_truth, _ = _reference()
    pb, eb = _virtual("proto-b")
    lossy_p, lossy_e = LossyBus(pb, 7), LossyBus(eb, 5)
    plant, ecu = FakePlant(), FakeEcu()
    pr, er, pn, en = run_lockstep_pair(plant, ecu, lossy_p, lossy_e, N, retransmit_s=0.005)
    pb.shutdown(), eb.shutdown()
    assert lossy_p.dropped > 50 and lossy_e.dropped > 50
    assert pr.exit_code == 0 and ecu.steps == N
    assert sum(pn.io.counts.resent.values()) > 0 and sum(en.io.counts.resent.values()) > 0
    assert [r["omega_e"] for r in pn.recorder.rows] == [t["omega_e"] for t in ref_truth]


def test_rejected_frames_are_counted_and_do_not_disturb():
    ref_truth, _ = _reference()
    pb, eb = _virtual("proto-c")
    intruder = open_bus("virtual:proto-c")
    codec = Codec("PLANT")
    good = codec.encode("PLANT_Speeds", {"EngineSpeed": 1.0})
    command = codec.specs[mapping.COMMAND_MESSAGES[0]]
    bad_crc = bytearray(good.data)
    bad_crc[0] ^= 0x5A
    garbage = [
        can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False),
        can.Message(arbitration_id=0x100, data=bytes(good.data) + b"\x00", is_extended_id=False),
        can.Message(arbitration_id=0x100, data=bytes(bad_crc), is_extended_id=False),
        can.Message(arbitration_id=command.frame_id, data=bytes(command.length), is_extended_id=False),
    ]
    stop = threading.Event()

    def inject():
        while not stop.is_set():
            for msg in garbage:
                intruder.send(msg)
            time.sleep(0.002)

    th = threading.Thread(target=inject)
    th.start()
    try:
        pr, er, pn, en = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, N)
    finally:
        stop.set()
        th.join()
    for b in (pb, eb, intruder):
        b.shutdown()
    assert pr.exit_code == 0
    assert [r["omega_e"] for r in pn.recorder.rows] == [t["omega_e"] for t in ref_truth]
    ecu_rx = en.supervisor.counts["PLANT_Speeds"].rejected
    assert ecu_rx["length"] > 0 and ecu_rx["crc"] > 0 and en.supervisor.unknown.get(0x123, 0) > 0
    assert pn.supervisor.counts[command.name].rejected["crc"] > 0  # an all-zero payload fails the E2E check


def test_udp_echoes_are_ignored_and_results_match_virtual(udp_bus):
    ref_truth, _ = _reference()
    pb, eb = open_bus(udp_bus), open_bus(udp_bus)
    try:
        pr, er, pn, en = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, N)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0
    assert pn.io.counts.echoes > 0 and en.io.counts.echoes > 0
    assert [r["omega_e"] for r in pn.recorder.rows] == [t["omega_e"] for t in ref_truth]


@pytest.mark.parametrize("who", ["ecu", "plant"])
def test_node_alone_reports_missing_peer_and_gives_up(who):
    from ecu.node import EcuNode
    from hilbus.runtime.endpoint import NodeIO
    from plant_emulator.node import PlantNode, TruthRecorder

    bus = open_bus(f"virtual:alone-{who}")
    lines: list[str] = []
    try:
        if who == "ecu":
            result = EcuNode(
                NodeIO(bus, Codec("ECU")), FakeEcu(), bus_spec="virtual", out=lines.append
            ).run_lockstep(timeout_s=0.3)
        else:
            node = PlantNode(
                NodeIO(bus, Codec("PLANT")),
                FakePlant(),
                recorder=TruthRecorder(None, False),
                bus_spec="virtual",
                out=lines.append,
            )
            result = node.run_lockstep(100, timeout_s=0.3, retransmit_s=0.02)
            assert sum(node.io.counts.resent.values()) > 0  # it kept offering step 0
    finally:
        bus.shutdown()
    assert result.exit_code == 2 and result.steps == 0
    assert ("plant" if who == "ecu" else "ECU") in result.reason and "\n" not in result.reason
