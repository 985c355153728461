"""The codec: round trips over the whole signal ranges, E2E P11 CRC checked independently, every small
corruption rejected, exact DLC, counter rules, and no exception for any received bytes."""

from __future__ import annotations

import itertools
import random

import can
import cantools
import pytest
from e2e.p11 import e2e_p11_check
from hypothesis import given, settings
from hypothesis import strategies as st

from hilbus.bus.codec import DEFAULT_DBC, REJECT_REASONS, Codec, Decoded, Rejected
from tests.e2e_oracle import crc8_sae_j1850, p11_crc
from tests.secoc_helpers import synced

DB = cantools.database.load_file(str(DEFAULT_DBC), strict=True)
NODES = ("ECU", "PLANT")


_CODECS = {node: Codec(node) for node in NODES}  # shared by the hypothesis tests (loading a DBC takes ~20 ms)
synced(*_CODECS.values())


def tx_messages():
    return [(node, name) for node in NODES for name in Codec(node).tx]


def frame(arbitration_id: int, data: bytes, **kw) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, data=bytearray(data), is_extended_id=False, **kw)


def grid_value(s, value: float) -> float:
    """Where ``value`` lands on the signal's grid (its raw value scaled back)."""
    return round((value - s.offset) / s.scale) * s.scale + s.offset


def app_signals(msg):
    return [s for s in msg.signals if not s.name.endswith(("_CRC", "_Counter", "_MAC")) and s.name != "SecOCChallenge"]


@pytest.mark.parametrize("node,name", tx_messages())
@settings(max_examples=60, deadline=None, derandomize=True)
@given(data=st.data())
def test_round_trip_over_the_whole_range(node, name, data):
    tx, rx = _CODECS[node], _CODECS["ECU" if node == "PLANT" else "PLANT"]
    rx.resync()
    msg = DB.get_message_by_name(name)
    values = {}
    for s in app_signals(msg):
        if s.choices:
            values[s.name] = data.draw(st.sampled_from(sorted(s.choices))) * s.scale + s.offset
        else:
            values[s.name] = data.draw(st.floats(s.minimum, s.maximum, allow_nan=False))
    out = rx.decode(tx.encode(name, values))
    assert isinstance(out, Decoded), out
    reference = DB.decode_message(msg.frame_id, tx.encode(name, values).data, decode_choices=False)
    for s in app_signals(msg):
        assert abs(out.signals[s.name] - values[s.name]) <= s.scale / 2 + 1e-9 * abs(values[s.name])
        assert out.signals[s.name] == pytest.approx(grid_value(s, values[s.name]), abs=1e-9)
        assert out.signals[s.name] == reference[s.name]


@pytest.mark.parametrize("node,name", tx_messages())
def test_extremes_and_saturation(node, name):
    tx, rx = Codec(node), Codec("ECU" if node == "PLANT" else "PLANT")
    synced(tx, rx)
    msg = DB.get_message_by_name(name)
    for pick in (lambda s: s.minimum, lambda s: s.maximum, lambda s: s.minimum - 1e6, lambda s: s.maximum + 1e6):
        values = {s.name: pick(s) for s in app_signals(msg)}
        out = rx.decode(tx.encode(name, values))
        for s in app_signals(msg):
            expected = s.minimum if values[s.name] <= s.minimum else s.maximum
            assert out.signals[s.name] == pytest.approx(expected, abs=s.scale / 2)


def test_missing_signals_take_the_start_values(plant, ecu):
    out = ecu.decode(plant.encode("PLANT_Speeds", {"EngineSpeed": 800.0}))
    assert out.signals == {"EngineSpeed": 800.0, "ClutchSpeed": 0.0, "WheelSpeed": 0.0}
    assert ecu.decode(plant.encode("PLANT_Driver", {})).signals["ShiftRequest"] == 0


def test_encode_refuses_nan_and_foreign_messages(plant):
    with pytest.raises(ValueError, match="NaN"):
        plant.encode("PLANT_Speeds", {"EngineSpeed": float("nan")})
    with pytest.raises(KeyError):
        plant.encode("ECU_Actuation", {})
    with pytest.raises(KeyError):
        plant.encode("NoSuchMessage", {})


@pytest.mark.parametrize("node,name", tx_messages())
def test_crc_matches_independent_implementations(node, name):
    codec = Codec(node)
    spec = codec.tx[name]
    data_id = DB.get_message_by_name(name).dbc.attributes["E2EDataID"].value
    rng = random.Random(spec.frame_id)
    for _ in range(40):
        values = {s: rng.uniform(spec.minimum[s], spec.maximum[s]) for s in spec.signals}
        msg = codec.encode(name, values)
        data = bytes(msg.data)
        assert len(data) == spec.length and msg.dlc == spec.length
        assert data[0] == p11_crc(data, data_id)
        assert e2e_p11_check(bytearray(data), data_id)
        assert not e2e_p11_check(bytearray(data), data_id ^ 0x0001)


def test_counter_runs_0_to_14_and_wraps(plant, ecu):
    seen = []
    for _ in range(40):
        out = ecu.decode(plant.encode("PLANT_Speeds", {}))
        assert isinstance(out, Decoded) and out.lost == 0
        seen.append(out.counter)
    assert seen == [i % 15 for i in range(40)]


def undetectable_by_crc8(error: bytes) -> bool:
    """Whether an error pattern slips through CRC-8 SAE J1850 with init 0 and no final xor: the CRC is
    linear, so the pattern passes iff its CRC-byte part equals the CRC of its payload part, whatever the
    frame's content and data id."""
    return error[0] == crc8_sae_j1850(error[1:])


@pytest.mark.parametrize("node,name", tx_messages())
def test_bit_flips_are_rejected(node, name):
    """Every 1- and 2-bit flip is rejected. 3-bit flips: the P11 CRC-8 (polynomial 0x1D, odd weight) has
    Hamming distance 3 at these lengths, so a few 3-bit patterns are undetectable by any P11 receiver; the
    codec must reject every other one, and the undetectable share must stay near the 1/256 of a random
    pattern (measured 0.44-0.50 %); the DBC range check rejects some of those too."""
    tx, rx = Codec(node), Codec("ECU" if node == "PLANT" else "PLANT")
    synced(tx, rx)
    spec = tx.tx[name]
    rng = random.Random(spec.data_id)
    good = bytes(tx.encode(name, {s: rng.uniform(spec.minimum[s], spec.maximum[s]) for s in spec.signals}).data)
    probe = frame(spec.frame_id, good)
    for nbits in (1, 2, 3):
        passed = total = 0
        for bits in itertools.combinations(range(len(good) * 8), nbits):
            error = bytearray(len(good))
            for b in bits:
                error[b // 8] ^= 1 << (b % 8)
            probe.data = bytearray(x ^ e for x, e in zip(good, error, strict=True))
            rx.resync()
            out = rx.decode(probe)
            total += 1
            if undetectable_by_crc8(bytes(error)):
                assert nbits == 3, f"{nbits}-bit pattern {error.hex()} must never pass a CRC-8"
                if spec.secoc is not None:  # past the CRC the MAC catches it (SecOC: docs/secoc.md)
                    assert isinstance(out, Rejected) and out.reason == "mac", error.hex()
                else:  # past the CRC, only the DBC range check can still catch it
                    assert isinstance(out, Decoded) or out.reason == "range"
                passed += isinstance(out, Decoded)
            else:
                assert isinstance(out, Rejected) and out.reason == "crc", (nbits, error.hex())
        if nbits == 3:
            assert passed / total < 2 / 256, f"{passed}/{total} 3-bit flips undetectable"


def test_masquerade_with_another_data_id_is_rejected(plant, ecu):
    """A frame whose CRC was built for another message's data id fails even with a plausible payload."""
    speeds = plant.encode("PLANT_Speeds", {"EngineSpeed": 1000.0})
    other_id = ecu.specs["ECU_Status"].frame_id  # same DLC (8), other data id
    plant_view = Codec("PLANT")
    out = plant_view.decode(frame(other_id, speeds.data))
    assert isinstance(out, Rejected) and out.reason == "crc"


@pytest.mark.parametrize("node,name", tx_messages())
def test_wrong_length_is_rejected_short_and_long(node, name):
    tx, rx = Codec(node), Codec("ECU" if node == "PLANT" else "PLANT")
    synced(tx, rx)
    spec = tx.tx[name]
    good = bytes(tx.encode(name, {}).data)
    for n in range(9):
        if n == spec.length:
            continue
        data = good[:n] if n < spec.length else good + bytes(n - spec.length)  # long: CRC still valid
        out = rx.decode(frame(spec.frame_id, data))
        assert isinstance(out, Rejected) and out.reason == "length" and out.name == name, n
    assert isinstance(rx.decode(frame(spec.frame_id, good)), Decoded)
    remote = can.Message(arbitration_id=spec.frame_id, is_remote_frame=True, dlc=spec.length, is_extended_id=False)
    assert rx.decode(remote).reason == "length"


def test_unknown_ids_and_frames_not_for_this_node(plant, ecu):
    for fid in (0x000, 0x123, 0x7FF):
        out = ecu.decode(frame(fid, bytes(8)))
        assert isinstance(out, Rejected) and out.reason == "unknown_id" and out.frame_id == fid
    speeds = plant.encode("PLANT_Speeds", {})
    extended = can.Message(arbitration_id=speeds.arbitration_id, data=speeds.data, is_extended_id=True)
    assert ecu.decode(extended).reason == "unknown_id"
    out = ecu.decode(ecu.encode("ECU_Status", {}))  # its own frame, as udp_multicast echoes it
    assert out.reason == "not_rx" and out.name == "ECU_Status"
    assert plant.decode(speeds).reason == "not_rx"


def test_own_identifies_the_frames_this_node_sends(plant, ecu):
    for name in plant.tx:
        msg = plant.encode(name, {})
        assert plant.own(msg) and not ecu.own(msg)
    for name in ecu.tx:
        msg = ecu.encode(name, {})
        assert ecu.own(msg) and not plant.own(msg)


def _speeds_with_counter(plant: Codec, counter: int) -> can.Message:
    plant._by_name["PLANT_Speeds"].counter = counter  # test hook: force the next TX counter
    return plant.encode("PLANT_Speeds", {})


def test_counter_repeat_gap_jump_and_resync(plant, ecu):
    """AUTOSAR E2E P11: +0 REPEATED (counter not taken), +1..MaxDeltaCounter passed (gap counted as lost),
    a larger step WRONGSEQUENCE: rejected, its counter taken as the new reference."""
    max_delta = ecu.rx["PLANT_Speeds"].max_delta_counter
    assert max_delta == 2
    first = _speeds_with_counter(plant, 5)
    assert isinstance(ecu.decode(first), Decoded)
    assert ecu.decode(first).reason == "counter_repeat"
    out = ecu.decode(_speeds_with_counter(plant, 7))  # one frame lost
    assert isinstance(out, Decoded) and out.lost == 1
    out = ecu.decode(_speeds_with_counter(plant, 11))  # delta 4 > MaxDeltaCounter
    assert isinstance(out, Rejected) and out.reason == "counter_jump"
    out = ecu.decode(_speeds_with_counter(plant, 12))  # in sequence with the jump's counter
    assert isinstance(out, Decoded) and out.lost == 0
    out = ecu.decode(_speeds_with_counter(plant, 0))  # 12 -> 0 across the wrap: delta 3
    assert isinstance(out, Rejected) and out.reason == "counter_jump"
    out = ecu.decode(_speeds_with_counter(plant, 1))
    assert isinstance(out, Decoded) and out.lost == 0
    assert ecu.decode(_speeds_with_counter(plant, 1)).reason == "counter_repeat"
    out = ecu.decode(_speeds_with_counter(plant, 0))  # one step back: delta 14
    assert isinstance(out, Rejected) and out.reason == "counter_jump"
    ecu.resync("PLANT_Speeds")
    assert isinstance(ecu.decode(_speeds_with_counter(plant, 0)), Decoded)


ALL_IDS = sorted({m.frame_id for m in DB.messages})


@settings(max_examples=3000, deadline=None, derandomize=True)
@given(
    node=st.sampled_from(NODES),
    arbitration_id=st.one_of(st.sampled_from(ALL_IDS), st.integers(0, 0x1FFFFFFF)),
    extended=st.booleans(),
    data=st.binary(min_size=0, max_size=64),
    remote=st.booleans(),
    error=st.booleans(),
    fd=st.booleans(),
)
def test_random_frames_never_raise(node, arbitration_id, extended, data, remote, error, fd):
    codec = _CODECS[node]
    msg = can.Message(
        arbitration_id=arbitration_id if extended else arbitration_id & 0x7FF,
        is_extended_id=extended,
        data=data,
        is_remote_frame=remote and not fd,
        is_error_frame=error,
        is_fd=fd,
        check=False,
    )
    out = codec.decode(msg)
    assert isinstance(out, (Decoded, Rejected))
    if isinstance(out, Rejected):
        assert out.reason in REJECT_REASONS


def test_random_payloads_of_the_right_length_are_almost_never_accepted(ecu):
    """A CRC-8 lets through about 1/256 of random payloads; measure it on 20 000 seeded frames."""
    rng = random.Random(20040601)
    accepted = 0
    trials = 20_000
    specs = list(ecu.rx.values())
    for i in range(trials):
        spec = specs[i % len(specs)]
        ecu.resync()
        out = ecu.decode(frame(spec.frame_id, bytes(rng.getrandbits(8) for _ in range(spec.length))))
        accepted += isinstance(out, Decoded)
    assert accepted / trials < 2.5 / 256


def test_message_specs_come_from_the_dbc(plant, ecu):
    assert set(plant.tx) == set(ecu.rx) and set(ecu.tx) == set(plant.rx)
    speeds = ecu.rx["PLANT_Speeds"]
    assert speeds.frame_id == 0x100 and speeds.length == 8 and speeds.cycle_time_s == pytest.approx(1e-3)
    assert speeds.send_type == "Cyclic" and speeds.data_id == 4097
    assert ecu.rx["PLANT_Gearbox"].cycle_time_s == pytest.approx(10e-3)
    assert ecu.rx["HIL_Step"].cycle_time_s is None and ecu.rx["HIL_Step"].send_type == "OnEvent"
    assert plant.rx["HIL_StepAck"].cycle_time_s is None
    assert ecu.bitrate == 1_000_000


def _protected(msg, raw: dict[str, int], data_id: int) -> bytearray:
    """A frame of ``msg`` with raw signal values written as given (no range check) and a valid P11 CRC,
    the CRC computed here with the independent bitwise CRC-8 over data id (low, high byte) and bytes 1..n-1."""
    values = {s.name: raw.get(s.name, 0) for s in msg.signals}
    data = bytearray(msg.encode(values, scaling=False, strict=False, padding=False))
    data[0] = p11_crc(data, data_id)
    return data


def test_a_crc_valid_frame_with_an_out_of_range_value_is_rejected(ecu):
    """Gear 6 does not exist (GearEngaged [0|5] in 3 bits): E2E passes, the plausibility check must not."""
    spec = ecu.rx["PLANT_Gearbox"]
    msg = DB.get_message_by_name("PLANT_Gearbox")
    good = _protected(msg, {"GearEngaged": 5, "Gearbox_Counter": 1}, spec.data_id)
    bad = _protected(msg, {"GearEngaged": 6, "Gearbox_Counter": 2}, spec.data_id)
    assert e2e_p11_check(bytearray(bad), spec.data_id)  # the transport is intact
    ecu.resync()
    assert isinstance(ecu.decode(frame(spec.frame_id, good)), Decoded)
    out = ecu.decode(frame(spec.frame_id, bad))
    assert isinstance(out, Rejected) and out.reason == "range"


@pytest.mark.parametrize("node,name", tx_messages())
def test_values_at_the_dbc_limits_are_not_range_rejected(node, name):
    tx = Codec(node)
    rx = Codec("PLANT" if node == "ECU" else "ECU")
    synced(tx, rx)
    spec = tx.tx[name]
    if name not in rx.rx:
        pytest.skip(f"{name} has no receiver node")
    for limits in (spec.minimum, spec.maximum):
        out = rx.decode(tx.encode(name, dict(limits)))
        assert isinstance(out, Decoded), (name, limits, out)
