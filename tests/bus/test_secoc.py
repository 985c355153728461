"""SecOC on the ECU's commands (docs/secoc.md): a frame without the key, a replay, a corrupted frame are never
used and are counted as what they are; a plain-CAN DBC still runs; a DBC enabling SecOC needs a key."""

from __future__ import annotations

import itertools
import random

import pytest

from hilbus.bus.codec import Codec, Decoded, Rejected
from hilbus.bus.dbc import DEFAULT_DBC, DbcError
from hilbus.bus.secoc import KEY_ENV, Challenges, Mac, new_key_hex
from hilbus.bus.supervision import RxSupervisor
from hilbus.contract.messages import ACTUATION, GEARBOX_CMD
from tests.secoc_helpers import challenge, keyed_pair, plain_dbc

KEY = bytes.fromhex(new_key_hex())
SPOOF = {"SolenoidCurrent": 2.0, "EngineTorqueRequest": 0.0}
REAL = {"SolenoidCurrent": 0.4, "EngineTorqueRequest": 30.0}


def _pair() -> tuple[Codec, Codec]:
    return keyed_pair(KEY)


_challenge = challenge


def test_genuine_commands_pass_across_challenges_and_gearbox_commands_too():
    plant, ecu = _pair()
    for k in range(400):
        if k % 100 == 99:
            _challenge(plant, ecu)
        got = plant.decode(ecu.encode(ACTUATION, REAL))
        assert isinstance(got, Decoded) and got.lost == 0 and got.signals["SolenoidCurrent"] == REAL["SolenoidCurrent"]
    assert isinstance(plant.decode(ecu.encode(GEARBOX_CMD, {"GearRequest": 2})), Decoded)


def test_a_forged_frame_with_a_valid_crc_and_the_right_next_counter_but_no_key_is_never_used():
    """The intruder has the DBC, so its CRC is valid, and follows the real counter; it lacks the key."""
    plant, ecu = _pair()
    intruder = Codec("ECU", key=bytes.fromhex(new_key_hex()))
    intruder.challenge = ecu.challenge  # it heard the challenge too
    sup = RxSupervisor(plant, start=0.0)
    t = 0.0
    for _ in range(20):  # VALID on the real commands
        t += 1e-3
        sup.on_frame(plant.decode(ecu.encode(ACTUATION, REAL)), t)
    used = 0
    for _ in range(1000):
        intruder._by_name[ACTUATION].tx_count = ecu._by_name[ACTUATION].tx_count  # the right next counter
        t += 1e-3
        result = plant.decode(intruder.encode(ACTUATION, SPOOF))
        assert isinstance(result, Rejected) and result.reason == "mac"
        used += sup.on_frame(result, t) is not None
    assert used == 0 and sup.values(ACTUATION, t)["SolenoidCurrent"] == REAL["SolenoidCurrent"]
    assert sup.counts[ACTUATION].rejected["mac"] == 1000
    assert [k for _, k, _ in sup.events] == ["E2E_INVALID"]  # reported, and the real frames still verify
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)


def test_an_exact_replay_of_an_earlier_authenticated_frame_is_rejected_as_replay():
    plant, ecu = _pair()
    recorded = [ecu.encode(ACTUATION, REAL) for _ in range(30)]
    for msg in recorded:
        assert isinstance(plant.decode(msg), Decoded)
    _challenge(plant, ecu)  # an old session's frames too: a new challenge since
    for msg in [recorded[-1], recorded[0], recorded[17], *recorded]:
        got = plant.decode(msg)
        assert isinstance(got, Rejected) and got.reason == "replay", got
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)


def test_every_1_to_3_bit_corruption_is_rejected():
    """All 1- and 2-bit flips of the 64-bit frame, 3000 random 3-bit ones: none is used (CRC or MAC)."""
    plant, ecu = _pair()
    rng = random.Random(11)
    flips = [*itertools.combinations(range(64), 1), *itertools.combinations(range(64), 2)]
    flips += [tuple(rng.sample(range(64), 3)) for _ in range(3000)]
    for bits in flips:
        msg = ecu.encode(ACTUATION, REAL)
        good = bytes(msg.data)
        data = bytearray(good)
        for b in bits:
            data[b // 8] ^= 1 << (b % 8)
        msg.data = data
        got = plant.decode(msg)
        assert isinstance(got, Rejected) and got.reason in ("crc", "mac"), (bits, got)
        msg.data = bytearray(good)
        assert isinstance(plant.decode(msg), Decoded)  # the real sender's frame still passes after it


def test_a_restarted_ecu_is_taken_at_the_next_challenge_and_its_old_frames_are_not():
    plant, ecu = _pair()
    old = [ecu.encode(ACTUATION, REAL) for _ in range(40)]
    for msg in old[:20]:
        assert isinstance(plant.decode(msg), Decoded)
    restarted = Codec("ECU", key=KEY)  # counts from 0, no challenge heard yet
    assert plant.decode(restarted.encode(ACTUATION, REAL)).reason == "mac"  # type: ignore[union-attr]
    _challenge(plant, restarted)
    first = plant.decode(restarted.encode(ACTUATION, REAL))  # authentic; its counter jumped from the old ECU's
    assert isinstance(first, Rejected) and first.reason == "counter_jump"  # one WRONGSEQUENCE, as under E2E alone
    for _ in range(5):
        assert isinstance(plant.decode(restarted.encode(ACTUATION, REAL)), Decoded)
    assert all(isinstance(r := plant.decode(m), Rejected) and r.reason in ("mac", "replay") for m in old)


def test_lockstep_challenges_repeat_run_to_run_realtime_ones_do_not_and_none_recurs():
    mac = Mac(KEY, 24)
    seeded = [Challenges(mac) for _ in range(2)]
    runs = [[c.issue() for _ in range(3000)] for c in seeded]
    assert runs[0] == runs[1] and len(set(runs[0])) == 3000 and 0 not in runs[0]
    random_ = Challenges(mac)
    random_.randomize()
    assert [random_.issue() for _ in range(3000)] != runs[0]


def test_a_plain_dbc_runs_unauthenticated_without_a_key(monkeypatch):
    monkeypatch.delenv(KEY_ENV)
    path = plain_dbc()
    plant, ecu = Codec("PLANT", path), Codec("ECU", path)
    assert plant.key_fingerprint is None and plant.contract_id != Codec("PLANT", key=KEY).contract_id
    msg = ecu.encode(ACTUATION, REAL)
    assert msg.data[5:] == b"\0\0\0"  # the three bytes the MAC would fill stay padding
    assert isinstance(plant.decode(msg), Decoded)


def test_a_dbc_enabling_secoc_without_a_key_is_one_line_naming_both_ways_to_give_it(monkeypatch):
    monkeypatch.delenv(KEY_ENV)
    for node in ("PLANT", "ECU"):
        with pytest.raises(DbcError) as err:
            Codec(node)
        text = str(err.value)
        assert "\n" not in text and "--secoc-key" in text and KEY_ENV in text and ACTUATION in text
    monkeypatch.setenv(KEY_ENV, "abc")
    with pytest.raises(DbcError, match=KEY_ENV):
        Codec("PLANT")


def test_secoc_enabled_on_a_message_the_code_does_not_authenticate_is_refused(tmp_path):
    text = DEFAULT_DBC.read_text().replace(
        'BA_ "SecOCEnabled" BO_ 528 1;', 'BA_ "SecOCEnabled" BO_ 528 1;\nBA_ "SecOCEnabled" BO_ 544 1;'
    )
    path = tmp_path / "status.dbc"
    path.write_text(text)
    with pytest.raises(DbcError, match="ECU_Status enables SecOC"):
        Codec("PLANT", path, key=KEY)


def test_a_restarted_ecu_gets_an_early_challenge_and_a_forgery_amid_real_frames_does_not():
    """The plant sends a challenge out of its period once a message failed its MAC twice in a row (a sender
    that lost its challenge), at most every 10 cycles; an intruder amid the real frames never triggers it."""
    from hilbus.bus.secoc import EARLY_EVERY

    plant, ecu = _pair()
    intruder = Codec("ECU", key=bytes.fromhex(new_key_hex()))
    for _ in range(3 * EARLY_EVERY):
        plant.decode(ecu.encode(ACTUATION, REAL))
        plant.decode(intruder.encode(ACTUATION, SPOOF))
        assert not plant.early_challenge()
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)  # the real ECU, then it dies
    restarted = Codec("ECU", key=KEY)
    asked = []
    for cycle in range(3 * EARLY_EVERY):
        plant.decode(restarted.encode(ACTUATION, REAL))
        if plant.early_challenge():
            asked.append(cycle)
            _challenge(plant, restarted)
    assert asked == [1]  # the second failure; then the restarted ECU is taken
    assert isinstance(plant.decode(restarted.encode(ACTUATION, REAL)), Decoded)
