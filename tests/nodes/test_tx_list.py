"""Issue 11: neither node ever transmits an id or a DLC outside its DBC list, whatever the bus does to it.

Both nodes run (stand-in models, real runtime) on the virtual bus under every fault the bench knows at once:
the deterministic transport model (random drops, bursts, late frames, duplicates, on every message), and an
intruder on the same channel sending CRC-valid fixed-counter and next-counter spoofs, replays, frames on each
node's own ids, random payloads, wrong DLCs, unknown, extended, remote and error frames. Every frame a node
hands its bus is checked against the DBC (read here with cantools): an 11-bit data frame, not CAN FD, with
the id and the length of a message that node sends. Also checked after a contract mismatch, where the run
ends early (each node sends its contract id before it stops).
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable

import can
import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.interface import open_bus
from hilbus.contract.messages import CONTRACT_ID_MESSAGES
from hilbus.runtime.transport_model import FaultRule, TransportSpec
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import in_background, run_lockstep_pair, run_realtime_pair
from tests.nodes.rx_fuzz import DB
from tests.nodes.test_e2e_intrusion import _moved_actuation

CONTRACT = {m for m, _ in CONTRACT_ID_MESSAGES.values()}  #: not spoofed: another contract id ends the run at once
TX_LIST = {node: {m.frame_id: m.length for m in DB.messages if m.senders == [node]} for node in ("ECU", "PLANT")}
#: every fault kind of the transport model, on every message of both nodes
EVERY_FAULT = TransportSpec(
    seed=11,
    delay_cycles=1,
    rules=(
        FaultRule(
            "*",
            drop_probability=0.05,
            bursts=((0.15, 0.02),),
            late_probability=0.03,
            late_cycles=2,
            duplicate_probability=0.03,
        ),
    ),
)


def _recording(bus: can.BusABC, sent: list[can.Message]) -> None:
    """Keep a copy of every frame handed to ``bus.send``."""
    send = bus.send

    def record(msg: can.Message, timeout: float | None = None) -> None:
        sent.append(
            can.Message(
                arbitration_id=msg.arbitration_id,
                data=bytes(msg.data),
                dlc=msg.dlc,
                is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame,
                is_fd=msg.is_fd,
                check=False,
            )
        )
        send(msg, timeout)

    bus.send = record  # type: ignore[method-assign]


def _outside_list(node: str, sent: list[can.Message]) -> list[str]:
    """The frames of ``sent`` that are not a data frame of one of ``node``'s DBC TX messages, described."""
    bad = []
    for m in sent:
        length = TX_LIST[node].get(m.arbitration_id)
        kind_ok = not (m.is_extended_id or m.is_remote_frame or m.is_error_frame or m.is_fd)
        if length is None or not kind_ok or m.dlc != length or len(m.data) != length:
            bad.append(f"{m.arbitration_id:#x} dlc {m.dlc} len {len(m.data)} ext {m.is_extended_id}")
    return bad


def _intruder(bus: can.BusABC, seed: int, kinds: range) -> Callable[[threading.Event], None]:
    """A sender of bad frames of ``kinds`` (0 fixed-counter spoof, 1 next-counter spoof, 2 replay of a spoof,
    3 random 11-bit, 4 extended, 5 remote, 6 error frame), one every 0.5 ms, until stopped."""
    rng = random.Random(seed)
    ecu, plant = Codec("ECU"), Codec("PLANT")
    every_id = sorted({m.frame_id for m in DB.messages}) + [0x0, 0x7FF, 0x123]
    replays: list[can.Message] = []

    def bad_frame() -> can.Message:
        pick = rng.choice(kinds)
        codec = rng.choice((ecu, plant))
        name = rng.choice(sorted(set(codec.tx) - CONTRACT))
        if pick <= 1:  # a spoof with a valid CRC: a fixed counter, or the next one
            layout = codec._by_name[name]
            if pick == 0:
                layout.counter = 7
            msg = codec.encode(name, {})
            replays.append(msg)
            return msg
        if pick == 2 and replays:
            return replays[rng.randrange(len(replays))]
        fid = rng.choice(every_id)
        data = bytes(rng.getrandbits(8) for _ in range(rng.randrange(9)))
        if pick == 3:
            return can.Message(arbitration_id=fid, data=data, is_extended_id=False)
        if pick == 4:
            return can.Message(arbitration_id=fid, data=data, is_extended_id=True)
        if pick == 5:
            return can.Message(arbitration_id=fid, is_remote_frame=True, dlc=rng.randrange(9), is_extended_id=False)
        return can.Message(arbitration_id=fid, is_error_frame=True, is_extended_id=False)

    def loop(stop: threading.Event) -> None:
        while not stop.is_set():
            bus.send(bad_frame())
            time.sleep(5e-4)

    return loop


#: lockstep takes junk only: a CRC-valid spoof on a data or marker id mixes the step's frame group, which the
#: protocol refuses until its peer timeout (a deliberate trade: lockstep is for benches without intruders)
INTRUDER_KINDS = {"lockstep": range(3, 7), "realtime": range(7)}


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_no_frame_outside_the_dbc_list_under_every_fault(mode):
    channel = f"virtual:txlist-{mode}"
    pb, eb, ib = open_bus(channel), open_bus(channel), open_bus(channel)
    sent: dict[str, list[can.Message]] = {"PLANT": [], "ECU": []}
    _recording(pb, sent["PLANT"])
    _recording(eb, sent["ECU"])
    try:
        with in_background(_intruder(ib, len(mode), INTRUDER_KINDS[mode])):
            if mode == "lockstep":
                pr, er, pn, _ = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, 400, spec=EVERY_FAULT, timeout_s=3.0)
            else:
                pr, er, pn, _ = run_realtime_pair(FakePlant(), FakeEcu(), pb, eb, 300, spec=EVERY_FAULT, timeout_s=3.0)
    finally:
        for b in (pb, eb, ib):
            b.shutdown()
    # the faults were there and the run went on under them
    assert pr.exit_code == 0, pr.reason
    assert pn.receiver.model is not None and sum(c["dropped_random"] for c in pn.receiver.model.counts.values())
    assert pn.supervisor.total_rejected() > 50 and pn.app.steps > 100, (pr.reason, pn.app.steps)
    for node in ("PLANT", "ECU"):
        assert len(sent[node]) > 100, node
        assert _outside_list(node, sent[node]) == [], node
        assert {m.arbitration_id for m in sent[node]} <= set(TX_LIST[node])


def test_no_frame_outside_the_dbc_list_when_the_contracts_differ(tmp_path):
    """A mismatch ends both runs early; what each sent on the way out is still on its list (its own DBC's:
    the ECU's moved ECU_Actuation id is one of its list there, not the contract's 0x110)."""
    moved = _moved_actuation(tmp_path)
    channel = "virtual:txlist-mismatch"
    pb, eb = open_bus(channel), open_bus(channel)
    sent: dict[str, list[can.Message]] = {"PLANT": [], "ECU": []}
    _recording(pb, sent["PLANT"])
    _recording(eb, sent["ECU"])
    try:
        pr, er, _, _ = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, 2000, ecu_dbc=moved, timeout_s=3.0)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 2 and er.exit_code == 2
    assert _outside_list("PLANT", sent["PLANT"]) == []
    ecu_list = {**TX_LIST["ECU"], 0x111: TX_LIST["ECU"][0x110]}
    ecu_list.pop(0x110)
    assert sent["ECU"] and all(ecu_list.get(m.arbitration_id) == len(m.data) == m.dlc for m in sent["ECU"])
