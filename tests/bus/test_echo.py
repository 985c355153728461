"""The endpoint's echo and foreign-frame rule (hilbus.runtime.endpoint, docs/bus-contract.md) on a bus that
hands every frame back to its sender, as udp_multicast does: an echo repeats one of the node's last
ECHO_MEMORY frames on that id (on the contract id only the latest), anything else on an own id is foreign,
and a foreign contract id frame is another node of this kind only with this DBC's contract id and a valid
CRC. Checks the rule where the mutation run (tools/mutation.py) found it unchecked."""

from __future__ import annotations

import can

from hilbus.bus.codec import Codec
from hilbus.runtime.endpoint import ECHO_MEMORY, Endpoint
from tests.nodes.test_e2e_intrusion import LoopbackBus

SPEEDS = "PLANT_Speeds"


class ListLog:
    def __init__(self) -> None:
        self.frames: list[can.Message] = []

    def log(self, msg: can.Message) -> None:
        self.frames.append(msg)


def _frame(msg: can.Message, *, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data), is_extended_id=extended)


def test_an_echo_is_one_of_the_last_frames_on_that_id_an_older_one_is_foreign():
    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    sent = []
    for k in range(ECHO_MEMORY + 1):  # each echo read back before the next frame, as on udp
        sent.append(plant.send(SPEEDS, {"EngineSpeed": 800.0 + k}))
        assert plant.drain() == []
    assert plant.counts.echoes == ECHO_MEMORY + 1 and not plant.counts.foreign
    bus.queue.extend(_frame(m) for m in sent[1:])  # replays of the last ECHO_MEMORY: told from echoes only by bytes
    plant.drain()
    assert plant.counts.echoes == 2 * ECHO_MEMORY + 1 and not plant.counts.foreign
    bus.queue.append(_frame(sent[0]))  # the oldest is out of the memory: another sender's
    plant.drain()
    assert plant.counts.foreign == {SPEEDS: 1} and plant.counts.twins == {}
    assert plant.counts.valid_foreign == {SPEEDS: 1}  # its CRC and length are right: another sender with the DBC
    bus.queue.append(_frame(sent[0]))
    plant.drain()
    assert plant.counts.foreign == plant.counts.valid_foreign == {SPEEDS: 2}
    assert plant.tx_lines()[-1] == f"foreign frames on own ids (not used; intrusion or a second sender): {SPEEDS}×2"
    bus.shutdown()


def test_on_the_contract_id_only_the_latest_own_frame_is_an_echo_an_earlier_one_is_a_twin():
    """A second node of this kind started later sends contract id frames this node sent before."""
    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    name = plant.codec.contract_tx[0]
    first = plant.send_due(None, [name])[0][0]
    plant.drain()
    plant.send_due(None, [name])
    plant.drain()
    assert plant.counts.echoes == 2 and not plant.counts.foreign
    bus.queue.append(_frame(first))
    plant.drain()
    assert plant.counts.foreign == {name: 1} and plant.counts.twins == {name: 1}
    bus.shutdown()


def test_foreign_contract_frames_before_the_first_own_one_are_judged_once_it_is_out():
    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    twin = Codec("PLANT")
    name, signal = twin.contract_tx
    frames = [twin.encode(name, {signal: twin.contract_id}) for _ in range(ECHO_MEMORY + 3)]
    bus.queue.extend(frames)
    plant.drain()
    assert plant.counts.foreign == {name: ECHO_MEMORY + 3} and plant.counts.twins == {}  # kept, not judged yet
    plant.send_due(None, [name])
    assert plant.counts.twins == {name: ECHO_MEMORY}  # the first ECHO_MEMORY kept, judged now
    plant.send_due(None, [name])
    assert plant.counts.twins == {name: ECHO_MEMORY}  # judged once
    bus.shutdown()


def test_a_contract_frame_of_another_length_or_a_bad_crc_is_no_twin_and_not_a_valid_one():
    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    name = plant.codec.contract_tx[0]
    own = plant.send_due(None, [name])[0][0]
    plant.drain()
    twin = Codec("PLANT")
    good = twin.encode(name, {twin.contract_tx[1]: twin.contract_id})
    bus.queue.append(can.Message(arbitration_id=own.arbitration_id, data=bytes(good.data)[:-1], is_extended_id=False))
    junk = bytearray(good.data)
    junk[3] ^= 0x01  # the CRC fails
    bus.queue.append(can.Message(arbitration_id=own.arbitration_id, data=bytes(junk), is_extended_id=False))
    plant.drain()
    assert plant.counts.foreign == {name: 2} and plant.counts.twins == {} and plant.counts.valid_foreign == {}
    bus.queue.append(_frame(twin.encode(name, {twin.contract_tx[1]: twin.contract_id})))  # (the first: an echo)
    plant.drain()
    assert plant.counts.valid_foreign == {name: 1} and plant.counts.twins == {name: 1}
    bus.shutdown()


def test_frames_from_others_are_counted_logged_and_stamped_with_the_step_time():
    bus = LoopbackBus()
    log = ListLog()
    ecu = Endpoint(bus, Codec("ECU"), log)
    peer = Codec("PLANT")
    ecu.sim_clock = lambda: 946_684_800.123
    frame = _frame(peer.encode(SPEEDS, {"EngineSpeed": 900.0}))
    frame.timestamp = 1.0
    bus.queue.append(frame)
    assert ecu.drain() == [frame] and frame.timestamp == 946_684_800.123
    assert ecu.counts.received == 1 and log.frames == [frame]
    ecu.defer_log = True  # lockstep: logged by flush_log while the peer computes
    bus.queue.append(_frame(peer.encode(SPEEDS, {"EngineSpeed": 901.0})))
    got = ecu.drain()
    assert len(log.frames) == 1 and ecu.counts.received == 2
    ecu.flush_log()
    assert log.frames[1:] == got
    bus.shutdown()


def test_an_extended_id_with_an_own_number_is_not_an_own_frame():
    bus = LoopbackBus()
    plant = Endpoint(bus, Codec("PLANT"))
    sent = plant.send(SPEEDS, {"EngineSpeed": 800.0})
    bus.queue.clear()
    bus.queue.append(_frame(sent, extended=True))
    assert len(plant.drain()) == 1 and plant.counts.echoes == 0 and not plant.counts.foreign
    bus.shutdown()
