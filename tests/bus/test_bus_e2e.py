"""E2E supervision per RX message (hilbus.bus.e2e, run by the receive supervision), judged against the
state machine the DBC declares (window 8, more than 1 failure -> INVALID, 3 good frames in a row to leave
INVALID, 1 at start-up) and against the attacks of issue 11: a spoof stream with a valid CRC and a fixed
counter, and one with the correct next counter, interleaved with the real sender's frames. On the contract
without SecOC (E2E alone); what the MAC adds is tests/bus/test_secoc.py's."""

from __future__ import annotations

import can
import pytest

from hilbus.bus.codec import Codec, Decoded, Rejected
from hilbus.bus.dbc import E2EConfig
from hilbus.bus.e2e import E2EMachine, E2EState
from hilbus.bus.supervision import RxSupervisor
from hilbus.contract.messages import ACTUATION
from tests.secoc_helpers import plain_dbc

PLAIN = plain_dbc()

REAL_A, SPOOF_A = 0.5, 2.0  #: solenoid currents of the real ECU and of the intruder [A]


def test_the_contract_declares_the_state_machine():
    cfg = Codec("PLANT", PLAIN).rx[ACTUATION].e2e
    assert cfg == E2EConfig(window=8, max_error_valid=1, min_ok_init=1, min_ok_invalid=3)


def test_state_machine_transitions():
    m = E2EMachine(E2EConfig(window=8, max_error_valid=1, min_ok_init=1, min_ok_invalid=3))
    assert m.state is E2EState.NODATA
    assert m.feed(True) and m.state is E2EState.VALID  # the first frame is a start (MinOkStateInit 1)
    assert not m.feed(False) and m.state is E2EState.VALID  # one failure in the window is tolerated ...
    assert not m.feed(True)  # ... but the good frame right after it is not trusted alone
    assert all(m.feed(True) for _ in range(6)) and m.errors == 1
    assert m.feed(True) and m.errors == 0  # the 8th frame after it pushes the failure out of the window
    assert not m.feed(False) and m.state is E2EState.VALID
    assert not m.feed(False) and m.state is E2EState.INVALID  # the second within 8 frames
    assert not m.feed(True) and not m.feed(True)  # two good frames are not enough ...
    assert not m.feed(False) and not m.feed(True) and not m.feed(True)  # ... and a failure starts again
    assert m.feed(True) and m.state is E2EState.VALID  # the third in a row
    m.reset()
    assert m.state is E2EState.NODATA and m.feed(True)


def test_init_with_more_than_one_frame_to_start():
    m = E2EMachine(E2EConfig(window=4, max_error_valid=0, min_ok_init=2, min_ok_invalid=2))
    assert not m.feed(True) and m.state is E2EState.INIT
    assert not m.feed(False) and m.state is E2EState.INVALID
    assert not m.feed(True) and m.feed(True) and m.state is E2EState.VALID
    assert not m.feed(False) and m.state is E2EState.INVALID  # no failure tolerated


def _actuation(ecu: Codec, current: float, counter: int | None = None) -> can.Message:
    """An ECU_Actuation frame with a valid E2E CRC; ``counter`` forces its alive counter (an intruder's)."""
    layout = ecu._by_name[ACTUATION]
    keep = layout.counter
    if counter is not None:
        layout.counter = counter
    msg = ecu.encode(ACTUATION, {"SolenoidCurrent": current, "EngineTorqueRequest": 0.0})
    if counter is not None:
        layout.counter = keep  # the real sender's own counter is not disturbed by the intruder
    return msg


DT = 5e-4  #: frame spacing: real and spoofed frames interleaved in the 1 ms period (within the deadline)


def _used_currents(frames: list[can.Message]) -> tuple[list[float], RxSupervisor, int]:
    """The currents the plant's supervision lets through, and the index of the last frame used."""
    plant = Codec("PLANT", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    used, last = [], -1
    for i, msg in enumerate(frames):
        got = sup.on_frame(plant.decode(msg), i * DT)
        if got is not None:
            used.append(got.signals["SolenoidCurrent"])
            last = i
    return used, sup, last


def test_a_fixed_counter_spoof_with_a_valid_crc_is_not_obeyed_and_is_flagged():
    """The real ECU's counter runs on; the intruder's stays at one value, one spoof after each real frame.
    Two consecutive good frames would need counter steps real -> spoof -> next real of 1..2 each, which sum
    to 1 mod 15: impossible, so once INVALID the message never validates while the spoofing goes on."""
    for fixed in range(15):
        ecu = Codec("ECU", PLAIN)
        frames = [_actuation(ecu, REAL_A) for _ in range(20)]  # a clean start: VALID
        for _ in range(200):
            frames += [_actuation(ecu, REAL_A), _actuation(ecu, SPOOF_A, counter=fixed)]
        used, sup, last = _used_currents(frames)
        assert sup.e2e[ACTUATION].state is E2EState.INVALID, fixed
        assert [k for _, k, _ in sup.events] == ["E2E_INVALID"]  # went INVALID once and stayed
        # one spoof may pass before the first failure (a counter step of 1..2 from the real one), none after:
        # the frame after a failure is not trusted alone, and the spoof is not held (back to a confirmed frame)
        assert used.count(SPOOF_A) <= 1, (fixed, used.count(SPOOF_A))
        assert sup.latest[ACTUATION]["SolenoidCurrent"] == REAL_A
        t_invalid = sup.events[0][0]
        assert last * DT < t_invalid <= (20 + 2 * 8) * DT  # INVALID within the window; nothing used after
        rejected = sup.counts[ACTUATION].rejected
        assert rejected["counter_repeat"] + rejected["counter_jump"] > 150 and rejected["e2e_invalid"] > 0


def test_a_next_counter_spoof_does_not_take_over():
    """The intruder sends the real sender's next counter just before it: the real frames are REPEATED
    from then on, and the message goes INVALID instead of following the intruder."""
    ecu, intruder = Codec("ECU", PLAIN), Codec("ECU", PLAIN)
    frames = [_actuation(ecu, REAL_A) for _ in range(20)]
    for _ in range(200):
        frames.append(_actuation(intruder, SPOOF_A, counter=ecu._by_name[ACTUATION].counter))
        frames.append(_actuation(ecu, REAL_A))
    used, sup, last = _used_currents(frames)
    assert used.count(SPOOF_A) <= 1 and sup.e2e[ACTUATION].state is E2EState.INVALID
    assert last * DT < sup.events[0][0] and sup.latest[ACTUATION]["SolenoidCurrent"] == REAL_A
    assert sup.counts[ACTUATION].rejected["counter_repeat"] >= 199
    assert [k for _, k, _ in sup.events] == ["E2E_INVALID"]


def test_a_legitimate_restart_resynchronises_within_three_frames():
    """A peer that restarts without a receive timeout (lockstep: simulated time waits) starts its counter
    anew: one WRONGSEQUENCE (one failure in the window is tolerated), and its frames are used again from the
    third on; after a receive timeout the first frame is used at once."""
    ecu = Codec("ECU", PLAIN)
    frames = [_actuation(ecu, REAL_A) for _ in range(9)]  # counters 0..8
    restarted = Codec("ECU", PLAIN)  # counters from 0 again: a step of 15 - 9 + 0 = 6 > MaxDeltaCounter
    frames += [_actuation(restarted, 1.0) for _ in range(3)]
    used, sup, _ = _used_currents(frames)
    # the jump is not used and takes the frame before it back; the next is not trusted alone; the third is
    assert used == [REAL_A] * 9 + [1.0] and sup.e2e[ACTUATION].state is E2EState.VALID
    assert sup.latest[ACTUATION]["SolenoidCurrent"] == 1.0
    plant = sup.codec
    sup.update(1.0)  # long silence: deadline passed, the machine back to NODATA
    assert sup.e2e[ACTUATION].state is E2EState.NODATA
    assert sup.on_frame(plant.decode(_actuation(Codec("ECU", PLAIN), 1.5)), 1.0) is not None


def test_corrupted_frames_are_dropped_without_invalidating_the_real_stream():
    ecu = Codec("ECU", PLAIN)
    frames = []
    for _ in range(50):
        good = _actuation(ecu, REAL_A)
        bad = bytearray(good.data)
        bad[2] ^= 0x01
        frames += [can.Message(arbitration_id=good.arbitration_id, data=bytes(bad), is_extended_id=False), good]
    used, sup, _ = _used_currents(frames)
    assert used == [REAL_A] * 50 and sup.counts[ACTUATION].rejected["crc"] == 50
    assert sup.e2e[ACTUATION].state is E2EState.VALID


@pytest.mark.parametrize("kind", ["repeat", "jump"])
def test_repeated_and_jumping_frames_are_never_used(kind):
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    first = _actuation(ecu, REAL_A)
    assert isinstance(plant.decode(first), Decoded)
    again = first if kind == "repeat" else _actuation(ecu, SPOOF_A, counter=5)
    out = plant.decode(again)
    assert isinstance(out, Rejected) and out.reason == ("counter_repeat" if kind == "repeat" else "counter_jump")
