"""Issue 11: two realtime pairs on one bus (the same udp port) used each other's frames as data, and all four
processes exited 0. Now the peer's contract id message, which each node's peer sends every 100 ms with its
own alive counter, shows two interleaved counter streams: each node ends its run with exit 2 and one line
naming the cross-talk. One peer losing frames or restarting is no cross-talk."""

from __future__ import annotations

import threading
import time

import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.interface import open_bus
from hilbus.bus.supervision import RxSupervisor
from hilbus.runtime.app import RunResult
from hilbus.runtime.endpoint import Endpoint
from hilbus.runtime.realtime import RealtimeOptions, run_realtime
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import Node, ecu_node, plant_node

CONTRACT_PERIOD_S = 0.1  #: PLANT_ContractId / ECU_ContractId GenMsgCycleTime
#: pair B's start after pair A's. Two nodes started within one cycle of each other send bit-identical
#: contract id frames (same id, same counter), which pass for each other's echoes: then only the
#: interleaving rule can tell, and it may not, once the other pair has left (docs/bus-contract.md)
STAGGER_S = 0.15


def _contract_frames(sender: Codec, n: int):
    name, signal = sender.contract_tx
    return [sender.encode(name, {signal: sender.contract_id}) for _ in range(n)]


def test_two_interleaved_contract_id_streams_are_cross_talk():
    ecu = Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    a, b = _contract_frames(Codec("PLANT"), 20), _contract_frames(Codec("PLANT"), 25)[5:]  # b started earlier
    for k in range(10):
        for j, frame in enumerate((a[k], b[k])):
            sup.on_frame(ecu.decode(frame), (2 * k + j) * CONTRACT_PERIOD_S / 2)
        if sup.cross_talk is not None:
            break
    assert sup.cross_talk is not None and sup.refusal == sup.cross_talk
    assert "PLANT_ContractId" in sup.cross_talk and "udp:PORT" in sup.cross_talk
    assert k <= 2  # within a few contract periods: two failures in the window of 8
    assert [kind for _, kind, _ in sup.events].count("CROSS_TALK") == 1


def test_one_peer_losing_frames_or_restarting_is_no_cross_talk():
    ecu = Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    frames = _contract_frames(Codec("PLANT"), 60)
    restarted = _contract_frames(Codec("PLANT"), 30)  # the peer restarted: its counter from 0 again
    stream = frames[:20] + frames[24:40] + restarted + frames[40:41]  # 4 lost, a restart
    for k, frame in enumerate(stream):
        sup.on_frame(ecu.decode(frame), k * CONTRACT_PERIOD_S)
    assert sup.cross_talk is None and sup.refusal is None


def _quiet(line: str) -> None:
    pass


@pytest.mark.parametrize("bus", ["virtual", "udp"])
def test_two_realtime_pairs_on_one_bus_end_with_one_line(quick_thread_switches, bus, udp_bus):
    """Pairs A and B on one udp port (issue 11's case), or one virtual channel: every frame reaches every node.
    Every node stops with exit 2 naming the cross-talk, within a second or two (the contract id comes every
    100 ms), long before its 3 s run or peer timeout."""
    channel = udp_bus if bus == "udp" else "virtual:cross-talk"
    buses = [open_bus(channel) for _ in range(4)]
    nodes: list[Node] = [
        plant_node(buses[0], FakePlant(), 3000, realtime=True),
        ecu_node(buses[1], FakeEcu()),
        plant_node(buses[2], FakePlant(), 3000, realtime=True),
        ecu_node(buses[3], FakeEcu()),
    ]
    results: dict[int, RunResult] = {}
    stop = threading.Event()

    def run(i: int) -> None:
        n = nodes[i]
        results[i] = run_realtime(n.app, n.endpoint, n.receiver, RealtimeOptions(timeout_s=3.0), stop, out=_quiet)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    t0 = time.monotonic()
    for i, th in enumerate(threads):
        if i == 2:  # pair B starts 150 ms after pair A, as a second run does (see the module docstring)
            time.sleep(STAGGER_S)
        th.start()
    try:
        for th in threads:
            th.join(timeout=10)
    finally:
        stop.set()
        for b in buses:
            b.shutdown()
    elapsed = time.monotonic() - t0
    assert len(results) == 4
    for i, r in results.items():
        assert r.exit_code == 2 and "cross-talk" in r.reason and "\n" not in r.reason, (i, r.reason)
    assert elapsed < 2.5, elapsed
    assert any(kind == "CROSS_TALK" for n in nodes for _, kind, _ in n.supervisor.events)


def test_a_second_node_of_a_kind_is_told_from_junk_on_its_contract_id():
    """The endpoint counts a foreign frame on its own contract id as another node of its kind only if it carries
    this DBC's contract id with a valid CRC, also when it came before the node's own first contract frame."""
    from tests.nodes.test_e2e_intrusion import LoopbackBus

    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    twin, other = Codec("PLANT"), Codec("PLANT")
    name, signal = twin.contract_tx
    bus.queue.append(twin.encode(name, {signal: twin.contract_id}))  # before the plant's own first one
    plant.drain()
    assert plant.counts.twins == {}
    plant.send_due(None, [name])
    plant.drain()  # the own echo
    assert plant.counts.twins == {name: 1}
    bus.queue.append(other.encode(name, {signal: twin.contract_id ^ 1}))  # a valid frame, another id
    junk = twin.encode(name, {signal: twin.contract_id})
    junk.data[3] ^= 0x10  # the right id, a bit flipped: CRC fails
    bus.queue.append(junk)
    plant.drain()
    assert plant.counts.twins == {name: 1} and plant.counts.foreign[name] == 3
    bus.shutdown()
