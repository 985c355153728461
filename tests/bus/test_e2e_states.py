"""The E2E state machine and the receive supervision against AUTOSAR E2E_SMCheck's rules and the receive
rule of docs/bus-contract.md, where the mutation run (tools/mutation.py) found them unchecked: the states'
names in the outputs, MinOkStateInit after a reset, the window sliding, a receive timeout, the confirmed
frame a counter failure goes back to, the events and summary lines."""

from __future__ import annotations

import can
import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.dbc import DEFAULT_DBC, E2EConfig
from hilbus.bus.e2e import E2EMachine, E2EState
from hilbus.bus.supervision import RxState, RxSupervisor
from hilbus.contract.messages import ACTUATION
from plant_emulator.node import e2e_summary
from tests.secoc_helpers import plain_dbc

PLAIN = plain_dbc()
REAL_A, SPOOF_A = 0.5, 2.0  #: solenoid currents of the real ECU and of an intruder [A]
DT = 1e-3  #: ECU_Actuation's cycle [s]; its receive deadline is 3 ms (GenMsgTimeoutTime)


def test_the_outputs_name_the_autosar_states():
    """run.json and the event lines carry E2E_SMCheck's state names (NODATA, INIT, VALID, INVALID)."""
    assert [s.value for s in E2EState] == ["nodata", "init", "valid", "invalid"]
    sup = RxSupervisor(Codec("PLANT", PLAIN), start=0.0)
    assert e2e_summary(sup)["messages"][ACTUATION]["state"] == "nodata"


@pytest.mark.parametrize("min_ok_init", [2, 3])
def test_after_a_reset_min_ok_init_good_frames_are_needed_again(min_ok_init):
    """AUTOSAR: a reset (E2E_SMCheckInit) clears the OK count; MinOkStateInit good frames in a row leave INIT."""
    m = E2EMachine(E2EConfig(window=4, max_error_valid=1, min_ok_init=min_ok_init, min_ok_invalid=3))
    for _ in range(2):  # from start-up, then again after a reset
        for _ in range(min_ok_init - 1):
            assert not m.feed(True) and m.state is E2EState.INIT
        assert m.feed(True) and m.state is E2EState.VALID
        m.reset()
        assert m.state is E2EState.NODATA


def test_the_window_slides_one_failure_tolerated_at_a_time():
    """Window 4, MaxErrorStateValid 1: failures 4 frames apart never make it INVALID, 3 apart do."""
    m = E2EMachine(E2EConfig(window=4, max_error_valid=1, min_ok_init=1, min_ok_invalid=2))
    assert m.feed(True)
    for _ in range(10):
        assert not m.feed(False) and m.state is E2EState.VALID
        assert [m.feed(True) for _ in range(3)] == [False, True, True]  # the first after it not alone
    assert not m.feed(False)
    assert [m.feed(True) for _ in range(2)] == [False, True]
    assert not m.feed(False) and m.state is E2EState.INVALID  # two failures within 4 frames
    assert m.ok_run == 0 and not m.feed(True) and m.feed(True) and m.state is E2EState.VALID
    assert m.errors == 0 and not m.window  # a new window from VALID on


def _actuation(ecu: Codec, current: float, counter: int | None = None):
    layout = ecu._by_name[ACTUATION]
    if counter is not None:
        layout.counter = counter
    return ecu.encode(ACTUATION, {"SolenoidCurrent": current, "EngineTorqueRequest": 0.0})


def test_a_frame_a_receive_timeout_followed_is_never_confirmed():
    """The rule: a counter failure takes the values back to the last frame that a good frame *in sequence*
    followed. A spoof that got through as the last frame before a receive timeout is followed by nothing in
    sequence (the next frame is a new start), so after a failure the real frame before it is held, not the
    spoof, though the message is past its deadline (RxTimeoutAction Hold)."""
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    t = 0.0
    for _ in range(10):
        t += DT
        assert sup.on_frame(plant.decode(_actuation(ecu, REAL_A)), t) is not None
    t += DT
    nxt = ecu._by_name[ACTUATION].counter
    assert sup.on_frame(plant.decode(_actuation(Codec("ECU", PLAIN), SPOOF_A, counter=nxt)), t) is not None
    t += 10 * DT  # silence past the 3 ms deadline
    assert sup.update(t) == [ACTUATION] and sup.e2e[ACTUATION].state is E2EState.NODATA
    resumed = _actuation(ecu, REAL_A)  # the real ECU again (its counter = the spoof's: a new start)
    assert sup.on_frame(plant.decode(resumed), t) is not None
    assert sup.on_frame(plant.decode(resumed), t + DT) is None  # REPEATED: back to the confirmed frame
    assert sup.state(ACTUATION, t + DT) is RxState.TIMEOUT
    assert sup.values(ACTUATION, t + DT)["SolenoidCurrent"] == REAL_A


def test_invalid_and_valid_again_are_events_and_summary_lines():
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    t = 0.0
    frames = [_actuation(ecu, REAL_A) for _ in range(3)]
    frames += [frames[-1], frames[-1]]  # two REPEATED in the window: INVALID
    frames += [_actuation(ecu, REAL_A) for _ in range(3)]  # three good in a row: VALID again
    for msg in frames:
        t += DT
        sup.on_frame(plant.decode(msg), t)
    assert [(round(e[0] / DT), e[1]) for e in sup.events] == [(5, "E2E_INVALID"), (8, "E2E_VALID")]
    assert sup.events[0][2] == f"{ACTUATION}: valid -> invalid (rejected so far: {{'counter_repeat': 2}})"
    assert sup.events[1][2].startswith(f"{ACTUATION}: invalid -> valid")
    assert sup.counts[ACTUATION].invalid == 1 and sup.counts[ACTUATION].rejected["e2e_invalid"] == 2
    assert sup.e2e_lines() == [f"E2E fault: {ACTUATION} INVALID 1× (2 passed frames not used while INVALID), now valid"]
    assert sup.cross_talk is None  # INVALID on a command message is no cross-talk (only the contract id's)


def test_one_frame_of_a_twin_is_cross_talk_once():
    """A second node of this kind (the endpoint counts its frames in ``twins``): one frame is enough; the
    refusal names the message and the fix, and is one event however often it is checked."""
    sup = RxSupervisor(Codec("PLANT", PLAIN), start=0.0)
    sup.update(0.1)
    assert sup.refusal is None
    sup.twins["PLANT_ContractId"] += 1
    sup.update(0.2)
    sup.check_twins(0.3)
    sup.update(0.4)
    assert sup.refusal == sup.cross_talk and "PLANT_ContractId" in sup.cross_talk and "udp:PORT" in sup.cross_talk
    assert [(t, k) for t, k, _ in sup.events] == [(0.2, "CROSS_TALK")]


def test_a_second_sender_in_lockstep_is_one_line_and_one_event():
    sup = RxSupervisor(Codec("PLANT", PLAIN), start=0.0)
    sup.second_sender(f"3 steps in a row held two different {ACTUATION} frames", 0.5)
    sup.second_sender("valid frames on own ids", 0.6)  # the first reason stands
    assert sup.refusal is not None and "\n" not in sup.refusal
    assert sup.refusal.startswith(f"second sender: 3 steps in a row held two different {ACTUATION} frames: ")
    assert "intruder" in sup.refusal and "udp:PORT" in sup.refusal
    assert [(t, k) for t, k, _ in sup.events] == [(0.5, "CROSS_TALK")]


def test_foreign_frames_are_one_event_per_burst():
    """E2E_FOREIGN once at the first foreign frame, and again only after a second without one."""
    sup = RxSupervisor(Codec("PLANT", PLAIN), start=0.0)
    for t, n in [(0.1, 1), (0.6, 3), (1.5, 4), (2.0, 4), (2.6, 5), (2.7, 5)]:
        sup.foreign["PLANT_Speeds"] = n  # the endpoint's count so far
        sup.update(t)
    assert [(t, k) for t, k, _ in sup.events] == [(0.1, "E2E_FOREIGN"), (2.6, "E2E_FOREIGN")]
    assert "PLANT_Speeds" in sup.events[0][2]


def test_first_deadlines_given_per_message_default_to_the_message_deadline():
    plant = Codec("PLANT", PLAIN)
    sup = RxSupervisor(plant, start=0.0, first_timeout_s={ACTUATION: 0.5})
    assert sup.first_timeout_s[ACTUATION] == 0.5
    assert sup.first_timeout_s["ECU_Status"] == sup.timeout_s["ECU_Status"] == pytest.approx(0.03)
    assert sup.state(ACTUATION, 0.4) is RxState.WAITING and sup.state("ECU_Status", 0.04) is RxState.FIRST_TIMEOUT


def test_rejections_are_counted_once_per_frame_by_reason_over_all_messages():
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    assert set(sup.rejected_total.values()) == {0}
    first = _actuation(ecu, REAL_A)
    sup.on_frame(plant.decode(first), DT)
    bad = ecu.encode("ECU_Status", {})
    bad.data[2] ^= 0x01
    for msg in (first, first, bad):  # two REPEATED (the second makes it INVALID), one CRC error
        sup.on_frame(plant.decode(msg), 2 * DT)
    sup.on_frame(plant.decode(_actuation(ecu, REAL_A)), 3 * DT)  # good, but refused while INVALID
    expected = {"counter_repeat": 2, "crc": 1, "e2e_invalid": 1}
    assert {r: n for r, n in sup.rejected_total.items() if n} == expected
    assert sup.total_rejected() == 4


def test_a_message_still_in_init_or_invalid_counts_as_unusable():
    """``e2e_invalid``: the ECU's input fault reads INIT and INVALID as 'values not used', VALID/NODATA not."""
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    sup.e2e[ACTUATION] = E2EMachine(E2EConfig(window=8, max_error_valid=1, min_ok_init=2, min_ok_invalid=3))
    assert not sup.e2e_invalid([ACTUATION])  # NODATA: nothing came yet, the deadline monitor's business
    first = _actuation(ecu, REAL_A)
    sup.on_frame(plant.decode(first), DT)
    assert sup.e2e[ACTUATION].state is E2EState.INIT and sup.e2e_invalid([ACTUATION, "ECU_Status"])
    sup.on_frame(plant.decode(_actuation(ecu, REAL_A)), 2 * DT)
    assert sup.e2e[ACTUATION].state is E2EState.VALID and not sup.e2e_invalid([ACTUATION])


def test_last_valid_is_the_newest_frame_of_the_messages_asked():
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    assert sup.last_valid() is None and not sup.all_received([ACTUATION])
    sup.on_frame(plant.decode(_actuation(ecu, REAL_A)), 0.004)
    sup.on_frame(plant.decode(ecu.encode("ECU_Status", {})), 0.002)
    assert sup.last_valid() == 0.004 and sup.last_valid(["ECU_Status"]) == 0.002
    assert sup.all_received([ACTUATION, "ECU_Status"]) and not sup.all_received()


def test_seen_line_names_other_messages_and_at_most_six_unknown_ids():
    plant = Codec("PLANT", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    for frame_id in range(0x300, 0x308):
        sup.on_frame(plant.decode(can.Message(arbitration_id=frame_id, data=b"\0", is_extended_id=False)), 0.0)
    own = plant.encode("PLANT_Speeds", {})
    sup.on_frame(plant.decode(own), 0.0)  # its own message: not received by the plant
    line = sup.seen_line()
    assert "PLANT_Speeds (not received by PLANT) ×1" in line
    assert "ids not in the DBC: 0x300×1" in line and "0x305×1" in line and "0x306" not in line
    assert sup.total_rejected() == 9


def test_reaching_a_first_deadline_in_whole_cycles_is_not_passing_it():
    """Lockstep ages are k * dt: at exactly the 3 ms deadline (float sums of 1 ms steps) the message is
    still WAITING, one cycle later it is late."""
    sup = RxSupervisor(Codec("PLANT", PLAIN), start=0.0)
    t = sum([DT] * 3)  # 0.003 as lockstep reaches it, 3 steps of 1 ms
    assert sup.state(ACTUATION, t) is RxState.WAITING and sup.state(ACTUATION, t + DT) is RxState.FIRST_TIMEOUT


def test_every_invalid_episode_and_every_refusal_is_counted():
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(plant, start=0.0)
    t = 0.0
    for _ in range(2):  # twice: VALID, two REPEATED (INVALID), two good refused, three good (VALID again)
        good = [_actuation(ecu, REAL_A) for _ in range(3)]
        for msg in [*good, good[-1], good[-1], *[_actuation(ecu, REAL_A) for _ in range(3)]]:
            t += DT
            sup.on_frame(plant.decode(msg), t)
    assert sup.counts[ACTUATION].invalid == 2
    assert sup.counts[ACTUATION].rejected["e2e_invalid"] == sup.rejected_total["e2e_invalid"] == 4
    assert [k for _, k, _ in sup.events] == ["E2E_INVALID", "E2E_VALID"] * 2


def test_a_contract_mismatch_is_an_event_of_its_kind():
    plant, ecu = Codec("PLANT", PLAIN), Codec("ECU", PLAIN)
    sup = RxSupervisor(ecu, start=0.0)
    other = {"PlantContractId": ecu.contract_id ^ 1}
    for t in (0.1, 0.2):
        sup.on_frame(ecu.decode(plant.encode("PLANT_ContractId", other)), t)
    assert [(t, k) for t, k, _ in sup.events] == [(0.2, "CONTRACT_MISMATCH")]
    assert sup.refusal is not None and sup.refusal.startswith("contract mismatch: the peer's DBC has contract id")


def test_the_view_substitutes_a_replace_message_past_its_deadline(tmp_path):
    """What the application reads (``view``) is the substitute too, not only ``values``: RxTimeoutAction
    Replace gives the DBC start values once the deadline passed."""
    text = DEFAULT_DBC.read_text().replace('BA_ "RxTimeoutAction" BO_ 514 0;', 'BA_ "RxTimeoutAction" BO_ 514 1;')
    dbc = tmp_path / "replace.dbc"
    dbc.write_text(text)
    plant, ecu = Codec("PLANT", dbc), Codec("ECU", dbc)
    sup = RxSupervisor(ecu, start=0.0)
    sup.on_frame(ecu.decode(plant.encode("PLANT_Driver", {"AccelPedal": 40.0})), 0.0)
    assert sup.view(0.030)["PLANT_Driver"]["AccelPedal"] == 40.0
    assert sup.view(0.031)["PLANT_Driver"]["AccelPedal"] == 0.0
