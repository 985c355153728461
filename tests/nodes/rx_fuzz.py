"""Frame generators and an independent oracle for fuzzing a node's receive path (tests/nodes/test_rx_fuzz.py).

The oracle knows only the DBC (through cantools, not the codec) and the E2E profile 11 rules written out in
``tests/e2e_oracle.py``: a frame's values may be used only if its DLC is the DBC's, its CRC byte is the P11
CRC over the data id and bytes 1..n-1, its alive counter is 0..14 and not a repeat of the last counter taken,
and every signal decodes within its DBC [min|max] (half a resolution step of slack for the float scaling).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cache, lru_cache

import can
import cantools
import numpy as np

from hilbus.bus.dbc import DEFAULT_DBC
from tests.e2e_oracle import crc8_sae_j1850

DB = cantools.database.load_file(str(DEFAULT_DBC), strict=True)
#: CRC-8 SAE J1850 by table: entry b is the bitwise oracle's CRC of the single byte b (init 0, no final XOR)
CRC_TABLE = np.array([crc8_sae_j1850(bytes([b])) for b in range(256)], dtype=np.uint8)
MODULO = 15  #: E2E P11 alive counter 0..14; 15 is invalid
GENUINE_SHARES = (0.98, 0.6, 0.9, 0.3)  #: share of real frames per block of the bulk stream
KINDS = ("genuine", "random", "crc_valid", "replay", "bitflip", "wrong_dlc", "odd", "spoof_next")


@cache
def data_id(msg: cantools.database.Message) -> int:
    """The message's E2E data id (DBC attribute ``E2EDataID``)."""
    return int(msg.dbc.attributes["E2EDataID"].value)


def crc(payload: bytes, did: int) -> int:
    """P11 CRC by table over data id (low, high byte) and bytes 1..n-1."""
    c = 0
    for b in (did & 0xFF, did >> 8, *payload[1:]):
        c = int(CRC_TABLE[c ^ b])
    return c


@cache
def app_signals(msg: cantools.database.Message) -> tuple[cantools.database.Signal, ...]:
    """The message's signals without the E2E counter and CRC and the SecOC MAC and challenge (SigType)."""
    return tuple(s for s in msg.signals if not s.name.endswith(("_CRC", "_Counter")) and not _secoc(s))


def _secoc(s: cantools.database.Signal) -> bool:
    role = s.dbc.attributes.get("SigType") if s.dbc is not None else None
    if role is None:
        return False
    choices = role.definition.choices  # an ENUM attribute: the value is the index of its name
    name = choices[role.value] if choices and isinstance(role.value, int) else role.value
    return str(name).startswith("SecOC")


@cache
def app_names(msg: cantools.database.Message) -> tuple[str, ...]:
    return tuple(s.name for s in app_signals(msg))


def in_range(msg: cantools.database.Message, values: dict[str, float]) -> bool:
    """Every application signal finite and within its DBC [min|max] (half a step of slack)."""
    for s in app_signals(msg):
        v = values[s.name]
        slack = s.scale / 2
        if not math.isfinite(v) or v < s.minimum - slack or v > s.maximum + slack:
            return False
    return True


def start_value(s: cantools.database.Signal) -> float:
    """GenSigStartValue (physical), else 0 within [min|max]: what a message reads before its first frame."""
    if s.raw_initial is not None:
        return float(s.raw_initial * s.scale + s.offset)
    return min(max(0.0, float(s.minimum)), float(s.maximum))


def frame(fid: int, data: bytes, **kw: object) -> can.Message:
    return can.Message(arbitration_id=fid, data=bytearray(data), is_extended_id=False, check=False, **kw)  # type: ignore[arg-type]


@lru_cache(maxsize=4096)  # the real streams repeat: decode each payload once
def content(msg: cantools.database.Message, data: bytes) -> tuple[float, ...] | None:
    """The application values of a CRC-valid payload (as :meth:`Oracle.key`), None if one is out of range."""
    values = DB.decode_message(msg.frame_id, data, decode_choices=False, scaling=True)
    return Oracle.key(msg, values) if in_range(msg, values) else None  # type: ignore[arg-type]


@dataclass
class Oracle:
    """What may be used, per RX message of one node: the counter last taken and the values seen valid."""

    rx: dict[int, cantools.database.Message]
    ref: dict[str, int | None] = field(default_factory=dict)
    valid: dict[str, set[tuple[float, ...]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for msg in self.rx.values():
            self.ref[msg.name] = None
            start = {s.name: start_value(s) for s in app_signals(msg)}
            self.valid[msg.name] = {self.key(msg, start)}

    @staticmethod
    def key(msg: cantools.database.Message, values: dict[str, float]) -> tuple[float, ...]:
        return tuple([round(values[n], 9) for n in app_names(msg)])

    def judge(self, m: can.Message) -> tuple[str, tuple[float, ...] | None] | None:
        """(message name, the values if the frame may be used) for a frame on an RX id, else None; takes
        the counter as P11 does (any frame that passed its CRC, unless it repeats the last one)."""
        msg = self.rx.get(m.arbitration_id)
        if msg is None or m.is_extended_id or m.is_error_frame or m.is_remote_frame:
            return None
        data = bytes(m.data or b"")
        if len(data) != msg.length or data[0] != crc(data, data_id(msg)):
            return msg.name, None
        counter = data[1] & 0x0F
        if counter == MODULO:
            return msg.name, None
        ref = self.ref[msg.name]
        if ref is not None and (counter - ref) % MODULO == 0:
            return msg.name, None
        self.ref[msg.name] = counter
        key = content(msg, data)
        if key is not None:
            self.valid[msg.name].add(key)
        return msg.name, key

    def forget(self, names: list[str]) -> None:
        """A receive timeout: the next frame of each may start anew (only ever makes the oracle more lenient)."""
        for n in names:
            self.ref[n] = None


@cache
def streams(node: str) -> dict[str, list[bytes]]:
    """The peer's real frames for each RX message of ``node``: 150 in sequence (counter +1 each), values drawn
    over each signal's whole range (a fixed seed: the same for every source)."""
    rng = np.random.default_rng(2004)
    return {m.name: _stream(m, rng) for m in rx_messages(node)}


def rx_messages(node: str) -> list[cantools.database.Message]:
    return [m for m in DB.messages if node in m.receivers and m.senders != [node]]


def _stream(msg: cantools.database.Message, rng: np.random.Generator, n: int = 150) -> list[bytes]:
    counter = next(s.name for s in msg.signals if s.name.endswith("_Counter"))
    crc_name = next(s.name for s in msg.signals if s.name.endswith("_CRC"))
    out = []
    for i in range(n):
        values: dict[str, float] = {counter: i % MODULO, crc_name: 0, **{s.name: 0 for s in msg.signals if _secoc(s)}}
        for s in app_signals(msg):
            v = int(rng.integers(0, 1 << s.length)) * s.scale + s.offset
            values[s.name] = min(max(v, s.minimum), s.maximum)
        data = bytearray(msg.encode(values, scaling=True, strict=False, padding=False))
        data[0] = crc(bytes(data), data_id(msg))
        out.append(bytes(data))
    return out


class FrameSource:
    """Seeded frames for one receiving node: the peer's real streams mixed with every kind of bad frame."""

    def __init__(self, node: str, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.rx = rx_messages(node)
        self.own = [m.frame_id for m in DB.messages if m.senders == [node]]
        self.streams = streams(node)
        self.pos = dict.fromkeys(self.streams, 0)

    def _next_genuine(self, msg: cantools.database.Message) -> bytes:
        stream = self.streams[msg.name]
        data = stream[self.pos[msg.name] % len(stream)]
        self.pos[msg.name] += 1
        return data

    def make(self, kind: str, msg: cantools.database.Message, noise: bytes, r: int) -> can.Message:
        """One frame of ``kind`` (see :data:`KINDS`) on or about ``msg``; ``noise`` (9 random bytes) and ``r``
        (a random int >= 2**20) pick everything random about it."""
        n = msg.length
        if kind == "genuine":
            return frame(msg.frame_id, self._next_genuine(msg))
        if kind == "random":
            return frame(msg.frame_id, noise[:n])
        if kind in ("crc_valid", "spoof_next"):
            data = bytearray(noise[:n])
            if kind == "spoof_next":
                stream = self.streams[msg.name]
                data[1] = (data[1] & 0xF0) | (stream[self.pos[msg.name] % len(stream)][1] & 0x0F)
            data[0] = crc(bytes(data), data_id(msg))
            return frame(msg.frame_id, data)
        if kind == "replay":
            stream = self.streams[msg.name]
            return frame(msg.frame_id, stream[r % max(1, min(self.pos[msg.name], len(stream)))])
        if kind == "bitflip":  # the real frame with 1-3 bits flipped on the way (so the real one is lost)
            data = bytearray(self._next_genuine(msg))
            for bit in {(r >> (6 * j + 2)) % (8 * n) for j in range(1 + r % 3)}:
                data[bit // 8] ^= 1 << (bit % 8)
            return frame(msg.frame_id, data)
        if kind == "wrong_dlc":
            return frame(msg.frame_id, noise[: (n + 1 + r % 8) % 9])
        return self._odd(msg, noise, r)

    def _odd(self, msg: cantools.database.Message, noise: bytes, r: int) -> can.Message:
        """An id nobody receives here, an own id, an extended id, a remote or an error frame."""
        pick, data = r % 5, noise[: (r >> 14) % 9]
        if pick == 0:
            return frame((r >> 3) % 0x800, data)
        if pick == 1:
            return frame(self.own[(r >> 3) % len(self.own)], data)
        if pick == 2:
            return can.Message(arbitration_id=msg.frame_id, data=data, is_extended_id=True, check=False)
        if pick == 3:
            return can.Message(arbitration_id=msg.frame_id, is_remote_frame=True, dlc=msg.length, is_extended_id=False)
        return can.Message(arbitration_id=msg.frame_id, is_error_frame=True, data=data, is_extended_id=False)

    def frames(self, count: int, block: int = 2000) -> Iterator[can.Message]:
        """``count`` frames in blocks of ``block``, each block with its share of the peer's real frames (from a
        quiet bus to an attack that leaves a third of the frames real); the rest of every other kind."""
        rng = self.rng
        for start in range(0, count, block):
            n = min(block, count - start)
            share = GENUINE_SHARES[(start // block) % len(GENUINE_SHARES)]
            msgs = rng.integers(0, len(self.rx), size=n).tolist()
            genuine = (rng.random(n) < share).tolist()
            kinds = rng.integers(1, len(KINDS), size=n).tolist()
            noise = rng.bytes(9 * n)
            rs = rng.integers(1 << 20, 1 << 40, size=n).tolist()
            for i in range(n):
                kind = "genuine" if genuine[i] else KINDS[kinds[i]]
                yield self.make(kind, self.rx[msgs[i]], noise[9 * i : 9 * i + 9], rs[i])
