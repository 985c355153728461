"""python-can's udp_multicast wire format, done faster for a lockstep node: packing a frame, knowing its echo.

python-can sends each frame as one msgpack map of 11 fields (``can.interfaces.udp_multicast.utils.
pack_message``). :class:`DatagramPacker` makes the same bytes from a template per frame shape (id, flags,
channel, DLC): only the timestamp and the data change from frame to frame. Each template is checked
against ``pack_message`` when it is made, and a shape whose bytes differ (another msgpack, another field
order) is packed by python-can, so the wire format is python-can's whatever happens.

:class:`SentMemory` remembers a node's last frames per own id, as data bytes and as the datagrams sent: an
echo (udp_multicast on Linux delivers a node's own datagrams back to it) is the same datagram, known before
it is unpacked.
"""

from __future__ import annotations

import struct
from collections import Counter, deque

import can
import msgpack
from can.interfaces.udp_multicast.utils import pack_message

#: python-can's field order; the timestamp comes first, the data eighth
_HEAD_FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel", "dlc")
_TAIL_FIELDS = ("is_fd", "bitrate_switch", "error_state_indicator")
_DOUBLE = struct.Struct(">d")
_Shape = tuple[int, bool, bool, bool, object, int, bool, bool, bool, int]


def _pk(value: object) -> bytes:
    return bytes(msgpack.packb(value, use_bin_type=True))


def _shape(msg: can.Message) -> _Shape:
    """What a template depends on: everything but the timestamp and the data bytes."""
    return (
        msg.arbitration_id,
        msg.is_extended_id,
        msg.is_remote_frame,
        msg.is_error_frame,
        msg.channel,
        msg.dlc,
        msg.is_fd,
        msg.bitrate_switch,
        msg.error_state_indicator,
        len(msg.data),
    )


class DatagramPacker:
    """``pack(msg)``: the bytes ``pack_message(msg)`` gives, from a verified template per frame shape."""

    def __init__(self) -> None:
        #: shape -> (before the timestamp's 8 bytes, between them and the data, after the data), or None
        self._templates: dict[_Shape, tuple[bytes, bytes, bytes] | None] = {}

    def _template(self, msg: can.Message) -> tuple[bytes, bytes, bytes] | None:
        """The three constant parts of ``msg``'s datagram, if they rebuild ``pack_message(msg)`` exactly."""
        head = b"\x8b" + _pk("timestamp") + b"\xcb"
        middle = b"".join(_pk(f) + _pk(getattr(msg, f)) for f in _HEAD_FIELDS) + _pk("data")
        middle += _pk(bytes(msg.data))[: -len(msg.data) or None]  # the bin header alone
        tail = b"".join(_pk(f) + _pk(getattr(msg, f)) for f in _TAIL_FIELDS)
        parts = (head, middle, tail)
        return parts if self._join(parts, msg) == pack_message(msg) else None

    @staticmethod
    def _join(parts: tuple[bytes, bytes, bytes], msg: can.Message) -> bytes:
        return b"".join((parts[0], _DOUBLE.pack(msg.timestamp), parts[1], msg.data, parts[2]))

    def pack(self, msg: can.Message) -> bytes:
        """``msg`` in python-can's udp_multicast wire format."""
        if type(msg.timestamp) is not float or msg.data is None:
            return pack_message(msg)
        shape = _shape(msg)
        try:
            parts = self._templates[shape]
        except KeyError:
            parts = self._templates[shape] = self._template(msg)
        return pack_message(msg) if parts is None else self._join(parts, msg)


class SentMemory:
    """The last ``depth`` frames sent on each of a node's own ids: their data bytes and their datagrams."""

    def __init__(self, own_ids: frozenset[int], depth: int) -> None:
        self.data: dict[int, deque[bytes]] = {i: deque(maxlen=depth) for i in own_ids}
        self._datagrams: dict[int, deque[bytes]] = {i: deque(maxlen=depth) for i in own_ids}
        #: every datagram in the per-id memories, with how often (a resend repeats one)
        self.datagrams: Counter[bytes] = Counter()

    def add(self, frame_id: int, data: bytes, datagram: bytes = b"") -> None:
        """One frame sent on own id ``frame_id``; ``datagram``: its bytes on the wire (b"" when unknown)."""
        self.data[frame_id].append(data)
        sent, counts = self._datagrams[frame_id], self.datagrams
        if len(sent) == sent.maxlen and sent[0]:
            oldest = sent[0]
            counts[oldest] -= 1
            if not counts[oldest]:
                del counts[oldest]
        sent.append(datagram)
        if datagram:
            counts[datagram] += 1
