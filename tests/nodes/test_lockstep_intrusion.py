"""Issue 11 in lockstep: another sender on the bus. A CRC-valid spoof on one of the peer's messages, and a
second bench on the same udp port, stalled both nodes until the peer timeout, which then blamed a silent
peer. The peer sends exactly one frame per message and step and resends the same bytes, so two different
frames of one message in one step are another sender's: the group is refused (the peer resends), one such
step is no reason to stop (the run stays equal to the clean one), three in a row end the run with exit 2
and one line naming the message."""

from __future__ import annotations

import math
import threading
import time

import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.interface import open_bus
from hilbus.contract.messages import ACTUATION
from hilbus.exit_codes import EXIT_USAGE
from hilbus.runtime.lockstep import LockstepOptions, run_follower, run_master
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import ecu_node, in_background, plant_node, run_lockstep_pair
from tests.nodes.reference import closed_loop
from tests.nodes.test_e2e_intrusion import SPOOF_A, RecordingPlant

N = 400
TIMEOUT_S = 20.0  #: the peer timeout: the old behaviour ended only after it
ATTACK_STEP = 100  #: the intruder starts once the plant has stepped this far
SPOOF_RPM = 5000.0  #: the intruder's engine speed; the stand-in plant's stays below 3000 rpm


def _spoof(codec: Codec, name: str) -> object:
    """A frame of ``name`` with a valid CRC and a fixed alive counter, as issue 11's intruder sent."""
    layout = codec._by_name[name]
    layout.counter, layout.tx_count = 7, 7
    signals = {"SolenoidCurrent": SPOOF_A} if name == ACTUATION else {"EngineSpeed": SPOOF_RPM}
    return codec.encode(name, signals)


def _attacked_run(name: str, frames: int | None, timeout_s: float = TIMEOUT_S):
    """Lockstep pair on the virtual bus; once the plant is at ATTACK_STEP an intruder with the DBC (and
    another key) sends ``frames`` spoofs of ``name`` (None: one every 2 ms until the end)."""
    channel = f"virtual:ls-spoof-{name}-{frames}"
    pb, eb, ib = open_bus(channel), open_bus(channel), open_bus(channel)
    plant, ecu = RecordingPlant(), FakeEcu()
    intruder = Codec("ECU" if name == ACTUATION else "PLANT", key=b"\x5a" * 16)

    def inject(stop: threading.Event) -> None:
        while not stop.is_set() and plant.k < ATTACK_STEP:
            time.sleep(1e-3)
        sent = 0
        while not stop.is_set() and (frames is None or sent < frames):
            ib.send(_spoof(intruder, name))
            sent += 1
            time.sleep(2e-3)

    try:
        with in_background(inject):
            pr, er, pn, en = run_lockstep_pair(plant, ecu, pb, eb, N, timeout_s=timeout_s)
    finally:
        for b in (pb, eb, ib):
            b.shutdown()
    return pr, er, pn, plant, ecu


@pytest.mark.parametrize("name", [ACTUATION, "PLANT_Speeds"])
def test_a_crc_valid_spoof_stream_ends_the_run_at_once_with_one_line(name):
    """The receiver sees two different frames of the message in its steps, its sender valid frames on its own
    id that it did not send: whichever counts three first ends at once with exit 2 and one line naming the
    message (before: both waited for the peer timeout and then blamed a silent peer); the other then finds
    its peer gone. No spoof is ever used."""
    timeout_s = 1.5  # the node that did not detect waits this out for the one that left
    pr, er, pn, plant, ecu = _attacked_run(name, None, timeout_s)
    first = min((pr, er), key=lambda r: r.wall_s)
    assert first.exit_code == EXIT_USAGE and first.wall_s < timeout_s / 2, (first.reason, first.wall_s)
    assert "\n" not in first.reason and "second sender" in first.reason and name in first.reason
    assert "intruder" in first.reason and pr.exit_code != 0
    assert ATTACK_STEP <= pr.steps < N
    assert SPOOF_A not in plant.currents  # a refused group is never used
    assert max(m.omega_e for m in ecu.inputs) < SPOOF_RPM * math.pi / 30  # nor the spoofed engine speed


def test_one_spoofed_frame_is_refused_and_the_run_equals_the_clean_one():
    """One spoof refuses one group; the ECU resends the same bytes, so every step still computes on exactly
    the clean run's inputs (the in-process reference with the DBC's quantization and cycle times)."""
    pr, er, pn, plant, _ = _attacked_run(ACTUATION, 1)
    ref = closed_loop(FakePlant(), FakeEcu(), N, quantize=True, hold=True)
    assert pr.exit_code == 0 and pr.steps == N, pr.reason
    assert pr.protocol["conflicts"] == 1 and SPOOF_A not in plant.currents
    assert [r["x_c"] for r in pn.recorder.rows] == [t["x_c"] for t in ref]


def test_two_lockstep_pairs_on_one_udp_port_end_with_one_line(udp_bus):
    """Pair B starts 150 ms after pair A on the same port. Before, every node stalled for its peer timeout
    and then blamed a silent or restarted peer (exit 3 or even 0). Now a node ends with exit 2 naming the
    other bench well before that timeout: a twin seen while a step waits, or two senders of one message."""
    buses = [open_bus(udp_bus) for _ in range(4)]
    nodes = [
        plant_node(buses[0], FakePlant(), 3000),
        ecu_node(buses[1], FakeEcu()),
        plant_node(buses[2], FakePlant(), 3000),
        ecu_node(buses[3], FakeEcu()),
    ]
    options = LockstepOptions(timeout_s=TIMEOUT_S)
    stop, results, first = threading.Event(), {}, []

    def run(i: int) -> None:
        n = nodes[i]
        role = run_master if i % 2 == 0 else run_follower
        results[i] = r = role(n.app, n.endpoint, n.receiver, options, stop, out=lambda line: None)
        if r.exit_code == EXIT_USAGE:
            first.append(time.monotonic())
            stop.set()  # the others are stopped once one node has refused: the test needs no more

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    t0 = time.monotonic()
    for i, th in enumerate(threads):
        if i == 2:
            time.sleep(0.15)
        th.start()
    try:
        stop.wait(TIMEOUT_S / 4)
    finally:
        stop.set()
        for th in threads:
            th.join(timeout=10)
        for b in buses:
            b.shutdown()
    assert first and first[0] - t0 < TIMEOUT_S / 4, [r.reason for r in results.values()]
    refused = [r for r in results.values() if r.exit_code == EXIT_USAGE]
    assert all("\n" not in r.reason and ("cross-talk" in r.reason or "second sender" in r.reason) for r in refused)
