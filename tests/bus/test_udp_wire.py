"""python-can's udp_multicast wire format from templates (the same bytes as ``pack_message``), and the
memory of sent datagrams that recognises own echoes before they are unpacked."""

from __future__ import annotations

import can
from can.interfaces.udp_multicast.utils import pack_message

from hilbus.bus.codec import Codec
from hilbus.runtime.udp_wire import DatagramPacker, SentMemory


def test_packed_datagrams_are_python_cans_bytes():
    packer = DatagramPacker()
    codec = Codec("PLANT")
    for i, name in enumerate(codec.tx):
        for t in (946_684_800.0 + i * 1e-3, 0.0, 1.5e9 + 0.123456789):
            msg = codec.encode(name, {}, timestamp=t)
            assert packer.pack(msg) == pack_message(msg)
    odd = [
        can.Message(timestamp=1.0, arbitration_id=0x1ABCDE, is_extended_id=True, data=b"\x01\x02"),
        can.Message(timestamp=2.0, arbitration_id=0x7FF, data=b"", channel="vcan0"),
        can.Message(timestamp=3, arbitration_id=0x10, data=b"\x00" * 8),  # an int timestamp: packed by python-can
        can.Message(timestamp=4.0, arbitration_id=0x20, is_remote_frame=True, dlc=3),
    ]
    for msg in odd:
        assert packer.pack(msg) == pack_message(msg)


def test_a_datagram_is_remembered_as_long_as_its_frame_is():
    mem = SentMemory(frozenset({0x100, 0x101}), depth=3)
    for k in range(3):
        mem.add(0x100, bytes([k]), b"d%d" % k)
    mem.add(0x100, b"\x02", b"d2")  # a resend: the same bytes again
    mem.add(0x101, b"\x09", b"other")
    assert set(mem.datagrams) == {b"d1", b"d2", b"other"} and list(mem.data[0x100]) == [b"\x01", b"\x02", b"\x02"]
    mem.add(0x100, b"\x03", b"d3")  # d1 goes, one copy of d2 stays in the last three frames
    assert set(mem.datagrams) == {b"d2", b"d3", b"other"}
    mem.add(0x100, b"\x04", b"")  # sent without a known datagram: it still takes its place in the memory
    mem.add(0x100, b"\x05", b"")
    assert set(mem.datagrams) == {b"d3", b"other"}
    mem.add(0x100, b"\x06", b"")
    assert set(mem.datagrams) == {b"other"}
