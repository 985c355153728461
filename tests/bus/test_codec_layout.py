"""The codec's shift-and-mask path gives cantools' bytes and values exactly (the DBC layout read once, so
the per-frame work is a few integer operations), and a layout it cannot do falls back to cantools."""

from __future__ import annotations

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hilbus.bus.codec import DEFAULT_DBC, Codec, _field, _pack, _unpack

DB = cantools.database.load_file(str(DEFAULT_DBC), strict=True)
LAYOUTS = {name: lay for node in ("PLANT", "ECU") for name, lay in Codec(node)._by_name.items()}


def _values(msg, draw, counter: int) -> dict[str, float]:
    """Every signal of ``msg``: anywhere in (and a little around) its DBC range, ends and grid points included."""
    values: dict[str, float] = {}
    for s in msg.signals:
        lo, hi = s.minimum, s.maximum
        on_grid = st.integers(0, round((hi - lo) / s.scale)).map(lambda n, s=s, lo=lo: lo + n * s.scale)
        values[s.name] = draw(st.one_of(st.floats(lo, hi), st.sampled_from([lo, hi]), on_grid))
    return (
        values
        | {s.name: 0 for s in msg.signals if s.name.endswith("_CRC")}
        | {s.name: counter for s in msg.signals if s.name.endswith("_Counter")}
    )


def test_every_contract_message_takes_the_fast_path():
    assert all(lay.fields is not None for lay in LAYOUTS.values())


@pytest.mark.parametrize("name", sorted(LAYOUTS))
@settings(max_examples=30, deadline=None)
@given(data=st.data(), counter=st.integers(0, 14))
def test_fast_encode_and_decode_equal_cantools(name, data, counter):
    msg, lay = DB.get_message_by_name(name), LAYOUTS[name]
    values = _values(msg, data.draw, counter)
    want = msg.encode(values, scaling=True, padding=False, strict=False)
    assert (_pack(lay.fields, values) | counter << 8).to_bytes(msg.length, "little") == want
    decoded = msg.decode(want, decode_choices=False, scaling=True)
    expected = [(k, v, type(v)) for k, v in decoded.items() if k not in (lay.crc_name, lay.counter_name)]
    assert [(k, v, type(v)) for k, v in _unpack(lay.fields, int.from_bytes(want, "little")).items()] == expected


def test_a_layout_the_fast_path_cannot_do_is_left_to_cantools():
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A\nBO_ 1 M: 2 A\n'
        ' SG_ Big : 7|8@0+ (1,0) [0|255] "" A\n SG_ F : 8|8@1- (0.5,0) [-64|63] "" A\n',
        database_format="dbc",
    )
    big, signed = db.messages[0].signals
    assert _field(big) is None  # big-endian (Motorola)
    f = _field(signed)
    assert f is not None and f[3]  # signed Intel: done here, two's complement
    for v in (-64.0, -0.5, 0.0, 63.0):
        assert _unpack((f,), _pack((f,), {"F": v})) == {"F": v}
    assert _pack((f,), {"F": 64.0}) is None  # does not fit its bits: cantools decides
