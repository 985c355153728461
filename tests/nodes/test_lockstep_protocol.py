"""The lockstep protocol with small stand-in plant/ECU: exactly one ECU computation per step on that
step's inputs, equal to an in-process loop that applies the DBC's quantization and cycle times, and
the same result when frames are lost, garbage is injected or the bus echoes own frames."""

from __future__ import annotations

import threading
import time

import can
import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.interface import open_bus
from hilbus.contract import mapping
from hilbus.exit_codes import EXIT_PEER
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import in_background, run_lockstep_pair
from tests.nodes.reference import closed_loop

N = 600  # steps (0.6 s simulated): every message period occurs many times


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
    # the drop periods are prime to the largest step: step 0 carries 6 plant frames (4 data, the contract
    # id, the marker) and 5 of the ECU's, so a period of 5 there would drop a frame of every resend
    lossy_p, lossy_e = LossyBus(pb, 7), LossyBus(eb, 6)
    plant, ecu = FakePlant(), FakeEcu()
    pr, er, pn, en = run_lockstep_pair(plant, ecu, lossy_p, lossy_e, N, retransmit_s=0.005)
    pb.shutdown(), eb.shutdown()
    assert lossy_p.dropped > 50 and lossy_e.dropped > 50
    assert pr.exit_code == 0 and ecu.steps == N
    assert sum(pn.endpoint.counts.resent.values()) > 0 and sum(en.endpoint.counts.resent.values()) > 0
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

    def inject(stop: threading.Event) -> None:
        while not stop.is_set():
            for msg in garbage:
                intruder.send(msg)
            time.sleep(0.002)

    with in_background(inject):
        pr, er, pn, en = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, N)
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
    assert pn.endpoint.counts.echoes > 0 and en.endpoint.counts.echoes > 0
    assert [r["omega_e"] for r in pn.recorder.rows] == [t["omega_e"] for t in ref_truth]


def _alone(who: str, bus, lines):
    from hilbus.runtime.lockstep import LockstepOptions, run_follower, run_master
    from tests.nodes.pairs import ecu_node, plant_node

    options = LockstepOptions(timeout_s=0.3, retransmit_s=0.02, bus_spec="virtual")
    if who == "ecu":
        n = ecu_node(bus, FakeEcu())
        return n, run_follower(n.app, n.endpoint, n.receiver, options, out=lines.append)
    n = plant_node(bus, FakePlant(), 100)
    return n, run_master(n.app, n.endpoint, n.receiver, options, out=lines.append)


@pytest.mark.parametrize("who", ["ecu", "plant"])
def test_node_alone_reports_missing_peer_and_gives_up(who):
    bus = open_bus(f"virtual:alone-{who}")
    lines: list[str] = []
    try:
        node, result = _alone(who, bus, lines)
    finally:
        bus.shutdown()
    if who == "plant":
        assert sum(node.endpoint.counts.resent.values()) > 0  # it kept offering step 0
    assert result.exit_code == EXIT_PEER and result.steps == 0
    assert ("plant" if who == "ecu" else "ECU") in result.reason and "\n" not in result.reason


@pytest.mark.parametrize("who", ["ecu", "plant"])
def test_a_peer_that_sends_only_invalid_or_foreign_frames_counts_as_silent(who):
    """Frames keep arriving, but none is valid from the peer: bad CRCs on its marker, a foreign id, the
    node's own ids from someone else. The timeout must fire as if the bus were quiet."""
    channel = f"virtual:junk-{who}"
    bus, junk = open_bus(channel), open_bus(channel)
    peer = Codec("PLANT" if who == "ecu" else "ECU")
    marker = peer.encode("HIL_Step" if who == "ecu" else "HIL_StepAck", {})
    bad = bytearray(marker.data)
    bad[0] ^= 0xFF
    frames = [
        can.Message(arbitration_id=marker.arbitration_id, data=bytes(bad), is_extended_id=False),
        can.Message(arbitration_id=0x5A5, data=b"\x00" * 8, is_extended_id=False),
    ]

    def spam(stop: threading.Event) -> None:
        while not stop.is_set():
            for msg in frames:
                junk.send(msg)
            time.sleep(0.002)

    lines: list[str] = []
    try:
        with in_background(spam):
            node, result = _alone(who, bus, lines)
    finally:
        bus.shutdown(), junk.shutdown()
    assert result.exit_code == EXIT_PEER and result.steps == 0, result.reason
    counts = node.supervisor.counts["HIL_Step" if who == "ecu" else "HIL_StepAck"]
    assert counts.rejected["crc"] > 10 and node.supervisor.unknown.get(0x5A5, 0) > 10


class DeadAfter:
    """A bus handle that stops sending for good after ``n`` frames: a node killed in mid-step."""

    def __init__(self, bus: can.BusABC, n: int) -> None:
        self.bus, self.n = bus, n

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.n -= 1
        if self.n >= 0:
            self.bus.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.bus.recv(timeout)


#: the ECU's frames up to and including step 300: ECU_Actuation + HIL_StepAck each step, plus ECU_GearboxCmd and
#: ECU_Status every 10th (steps 0, 10, ..., 300) and ECU_ContractId every 100th (0, 100, 200, 300)
SENT_TO_300 = 2 * 301 + 2 * 31 + 4


@pytest.mark.parametrize("dies_after", [SENT_TO_300 + 1, SENT_TO_300 + 2])  # mid-answer of step 301, or after it
def test_a_restarted_follower_is_taken_at_the_next_complete_step(dies_after):
    """The ECU dies (mid-answer or between steps) and a fresh one (its alive counters from 0 again, its
    state new) joins: the master resends the open step until the new follower answers, and the run ends
    with every step done. Nothing waits on an alive counter the master has seen before."""
    from hilbus.runtime.lockstep import LockstepOptions, run_follower, run_master
    from tests.nodes.pairs import ecu_node, plant_node

    channel = f"virtual:restart-{dies_after}"
    pb, eb1 = open_bus(channel), open_bus(channel)
    eb2 = None
    # the peer timeout only bounds a hang: generous, so a loaded CI host (threads starved for seconds) cannot
    # end the run while the new follower is still starting
    options = LockstepOptions(timeout_s=20.0, retransmit_s=0.01)
    pn = plant_node(pb, FakePlant(), N)
    first, second = FakeEcu(), FakeEcu()
    e1 = ecu_node(DeadAfter(eb1, dies_after), first)
    stop1, stop2 = threading.Event(), threading.Event()
    th1 = threading.Thread(target=lambda: run_follower(e1.app, e1.endpoint, e1.receiver, options, stop1))
    th1.start()
    results = {}
    pt = threading.Thread(
        target=lambda: results.setdefault("plant", run_master(pn.app, pn.endpoint, pn.receiver, options))
    )
    pt.start()
    try:
        while pt.is_alive() and not (first.steps >= 302 and pn.endpoint.counts.resent):
            time.sleep(0.01)  # the master is now resending the step the dead ECU left open
        stop1.set()
        th1.join()
        eb2 = open_bus(channel)  # the new ECU joins the bus now, as a restarted process does
        e2 = ecu_node(eb2, second)
        th2 = threading.Thread(
            target=lambda: results.setdefault("ecu", run_follower(e2.app, e2.endpoint, e2.receiver, options, stop2))
        )
        th2.start()
        pt.join(timeout=30)
    finally:
        stop2.set()
        if eb2 is not None:
            th2.join(timeout=5)
        for b in (pb, eb1, eb2):
            if b is not None:
                b.shutdown()
    pr = results["plant"]
    assert pr.exit_code == 0 and pr.steps == N, pr.reason
    # every step was computed once by one ECU or the other, except the few the new one spends waiting for
    # one frame of every plant message (the 10 ms ones: at most 10 steps); the dead one's last answer may
    # have been lost, so that step is computed twice
    assert N - 10 <= first.steps + second.steps <= N + 1 and first.steps in (302, 303), (first.steps, second.steps)
    assert pr.protocol.get("resends", 0) >= 1
