"""hilbus.bus.secoc against independent references, where the mutation run (tools/mutation.py) found it
unchecked: the CMAC against RFC 4493's test vectors, the key's file and variable, the freshness window
(docs/secoc.md: the next 1..14 counts under the challenge in use, the previous challenge closed once the
sender moved on), the challenge rotation and the early-challenge rate limit."""

from __future__ import annotations

import hashlib

import pytest

from hilbus.bus.codec import Codec, Decoded, Rejected
from hilbus.bus.secoc import (
    EARLY_EVERY,
    KEY_ENV,
    NO_CHALLENGE,
    Challenges,
    Mac,
    SecOCKeyError,
    fingerprint,
    load_key,
    new_key_hex,
    parse_key,
)
from hilbus.contract.messages import ACTUATION, PLANT_CONTRACT
from tests.secoc_helpers import challenge, keyed_pair

RFC_KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")  #: RFC 4493 section 4
RFC_M16 = bytes.fromhex("6bc1bee22e409f96e93d7e117393172a")
RFC_T16 = bytes.fromhex("070a16b46b4d4144f79bdd9dd04a287c")
RFC_M40 = RFC_M16 + bytes.fromhex("ae2d8a571e03ac9c9eb76fac45af8e5130c81c46a35ce411")
RFC_T40 = bytes.fromhex("dfa66747de9ae63030ca32611497c827")

KEY = bytes.fromhex(new_key_hex())
REAL = {"SolenoidCurrent": 0.4, "EngineTorqueRequest": 30.0}


@pytest.mark.parametrize(("message", "tag"), [(RFC_M16, RFC_T16), (RFC_M40, RFC_T40)])
@pytest.mark.parametrize("mac_bits", [24, 64, 128])
def test_the_mac_is_rfc_4493_cmac_aes_128_over_id_payload_and_fv_truncated(message, tag, mac_bits):
    """The MAC input is data id (2 bytes) | payload | challenge (2) | count (4), big-endian: split the RFC's
    message that way and the truncated tag is the RFC's first bytes."""
    data_id, payload = int.from_bytes(message[:2], "big"), message[2:-6]
    challenge, count = int.from_bytes(message[-6:-4], "big"), int.from_bytes(message[-4:], "big")
    mac = Mac(RFC_KEY, mac_bits)
    assert mac.nbytes == mac_bits // 8
    assert mac.tag(data_id, payload, challenge, count) == tag[: mac_bits // 8]
    assert mac.tag(data_id, payload, challenge, count) == mac.tag(data_id, payload, challenge, count)  # a copy each


def test_a_key_is_32_hex_digits_from_a_file_or_the_variable(tmp_path):
    key_hex = new_key_hex()
    assert len(key_hex) == 32 and len(bytes.fromhex(key_hex)) == 16 and new_key_hex() != key_hex
    assert parse_key(f"  {key_hex.upper()}\n", "x") == bytes.fromhex(key_hex)  # whitespace and case ignored
    path = tmp_path / "key"
    path.write_text(key_hex + "\n")
    assert load_key(path, env={}) == bytes.fromhex(key_hex)
    assert load_key(str(path), env={KEY_ENV: new_key_hex()}) == bytes.fromhex(key_hex)  # the file wins
    assert load_key(None, env={KEY_ENV: key_hex}) == bytes.fromhex(key_hex)
    assert load_key(None, env={}) is None and load_key(None, env={KEY_ENV: ""}) is None


@pytest.mark.parametrize("text", ["abc", "00" * 15, "00" * 17, "zz" * 16, ""])
def test_a_bad_key_is_one_line_naming_where_and_the_fix(text):
    with pytest.raises(SecOCKeyError) as err:
        parse_key(text, "--secoc-key k.hex")
    msg = str(err.value)
    assert msg == f"--secoc-key k.hex: a SecOC key is 32 hex digits (AES-128); got {len(text)} characters"


def test_an_unreadable_key_file_names_the_file(tmp_path):
    for path in (tmp_path / "missing", tmp_path):  # no file; a folder
        with pytest.raises(SecOCKeyError) as err:
            load_key(path, env={KEY_ENV: new_key_hex()})
        assert str(err.value).startswith(f"--secoc-key {path}: cannot read it (") and "\n" not in str(err.value)


def test_the_fingerprint_is_sha256_of_sha256_never_the_key():
    key = bytes(range(16))
    assert fingerprint(key) == hashlib.sha256(hashlib.sha256(key).digest()).hexdigest()[:16]
    assert len(fingerprint(key)) == 16 and key.hex()[:16] not in fingerprint(key)


def test_challenges_rotate_never_repeat_and_are_never_the_no_challenge_value():
    c = Challenges(Mac(KEY, 24))
    assert c.current is None and c.previous is None
    issued = [c.issue() for _ in range(5000)]
    assert len(set(issued)) == 5000 and NO_CHALLENGE not in issued
    assert (c.previous, c.current) == (issued[-2], issued[-1])
    assert all(0 <= v < 1 << 16 for v in issued)


def test_the_early_challenge_needs_failures_and_waits_its_ten_cycles():
    """docs/secoc.md: at most one early challenge per 10 cycles (10 ms), and only while a sender fails."""
    assert EARLY_EVERY == 10
    c = Challenges(Mac(KEY, 24))
    assert [c.early(True) for _ in range(10)] == [False] * 9 + [True]  # from start-up, too
    c.issue()
    assert [c.early(True) for _ in range(10)] == [False] * 9 + [True]
    c.issue()  # the early one went out: ten cycles again
    assert not any(c.early(True) for _ in range(9)) and c.early(True)
    assert not any(c.early(False) for _ in range(30))  # nothing failing, never early


def test_the_plant_asks_early_after_the_second_failure_in_a_row_from_start_up():
    """A sender that never heard a challenge (a restarted ECU) fails; the second failure in a row with no
    good frame between asks for an early challenge, the first does not (docs/secoc.md, Restart)."""
    plant = Codec("PLANT", key=KEY)
    assert not any(plant.early_challenge() for _ in range(10))  # ten quiet cycles: the rate limit is met
    lost = Codec("ECU", key=KEY)  # challenge unknown: its frames fail
    assert plant.decode(lost.encode(ACTUATION, REAL)).reason == "mac"  # type: ignore[union-attr]
    assert not plant.early_challenge()
    assert plant.decode(lost.encode(ACTUATION, REAL)).reason == "mac"  # type: ignore[union-attr]
    assert plant.early_challenge()


def test_realtime_challenges_are_16_bit_random_and_never_the_no_challenge_value():
    c = Challenges(Mac(KEY, 24))
    c.randomize()
    drawn = [c.issue() for _ in range(4000)]
    assert all(0 < v < 1 << 16 for v in drawn) and len(set(drawn)) == 4000
    assert max(drawn) >= 1 << 15  # the whole 16 bits are used (P(all 4000 below 2^15) = 2^-4000)


def test_the_key_variable_is_the_documented_one():
    assert KEY_ENV == "AMT_SECOC_KEY"  # README and docs/secoc.md name it


def _pair() -> tuple[Codec, Codec]:
    return keyed_pair(KEY)


_challenge = challenge


@pytest.mark.parametrize("lost", [1, 12, 13])
def test_counts_up_to_14_ahead_verify_15_ahead_does_not(lost):
    """After ``lost`` frames lost, the next verifies (1..14 ahead): E2E then judges the counter step (a jump
    beyond MaxDeltaCounter 2 is counter_jump, not mac). 14 lost puts the count 15 ahead: the counter nibble
    repeats, the count cannot be reconstructed, the frame fails its MAC."""
    plant, ecu = _pair()
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)
    for _ in range(lost):
        ecu.encode(ACTUATION, REAL)
    got = plant.decode(ecu.encode(ACTUATION, REAL))
    if lost == 1:
        assert isinstance(got, Decoded) and got.lost == 1
    else:
        assert isinstance(got, Rejected) and got.reason == "counter_jump"  # authentic; E2E's verdict
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)
    plant2, ecu2 = _pair()
    assert isinstance(plant2.decode(ecu2.encode(ACTUATION, REAL)), Decoded)
    for _ in range(14):
        ecu2.encode(ACTUATION, REAL)
    got = plant2.decode(ecu2.encode(ACTUATION, REAL))
    assert isinstance(got, Rejected) and got.reason == "mac"


def test_the_previous_challenge_holds_until_the_sender_moves_on_then_closes():
    """A new challenge the ECU has not heard yet leaves the previous one open (realtime latency); the ECU's
    first frame under the new one closes it: a frame under the old one with the next count then fails."""
    plant, ecu = _pair()
    stale = Codec("ECU", key=KEY)  # has the key and the first challenge, and never hears another
    stale.challenge = ecu.challenge
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)
    second = plant.encode(PLANT_CONTRACT, {"PlantContractId": plant.contract_id})  # not heard yet
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)  # the previous one still verifies
    stale._by_name[ACTUATION].tx_count = ecu._by_name[ACTUATION].tx_count
    assert isinstance(plant.decode(stale.encode(ACTUATION, REAL)), Decoded)  # still open: the key verifies
    assert isinstance(ecu.decode(second), Decoded)  # the ECU moves on
    ecu.encode(ACTUATION, REAL)  # (its count the stale sender used: lost)
    assert isinstance(plant.decode(ecu.encode(ACTUATION, REAL)), Decoded)
    got = plant.decode(stale.encode(ACTUATION, REAL))  # the first challenge's next count, a genuine MAC
    assert isinstance(got, Rejected) and got.reason == "mac"


def test_a_run_longer_than_the_challenge_space_goes_on_and_never_reissues_the_live_two():
    """70 000 challenges (more than the 65 535 there are: two hours of 100 ms ones): the old ones are
    forgotten once half are used, never the current and previous one, which a sender may still be using."""
    c = Challenges(Mac(KEY, 24))
    issued = [c.issue() for _ in range(70_000)]
    assert len(set(issued[: 1 << 15])) == 1 << 15  # none recurs within the first half of the space
    assert all(v not in (issued[i - 1], issued[i - 2]) for i, v in enumerate(issued) if i >= 2)
    assert NO_CHALLENGE not in issued


def test_the_last_4096_accepted_frames_are_told_as_replays_older_ones_fail_their_mac():
    """The receiver remembers what it accepted (per message, bounded), to name an exact replay; a frame older
    than that is still refused, as a MAC failure (its count is behind)."""
    plant, ecu = _pair()
    frames = [ecu.encode(ACTUATION, REAL) for _ in range(4100)]
    for msg in frames:
        assert isinstance(plant.decode(msg), Decoded)
    assert plant.decode(frames[4]).reason == "replay"  # type: ignore[union-attr]  # the 4096th newest
    assert plant.decode(frames[3]).reason == "mac"  # type: ignore[union-attr]  # forgotten


def test_a_key_file_with_a_bad_key_names_the_file(tmp_path):
    path = tmp_path / "short.key"
    path.write_text("abc\n")
    with pytest.raises(SecOCKeyError, match=rf"^--secoc-key {path}: a SecOC key is 32 hex digits"):
        load_key(path, env={})
