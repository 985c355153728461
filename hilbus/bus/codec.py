"""DBC codec for one node: cantools for the signal layout, autosar-e2e for the E2E profile 11 CRC, and
the one place the alive counter is handled (filled on send, checked on receive, forgotten on ``resync``).

What each message is (roles, data id, maximum counter delta) comes from ``hilbus.bus.dbc``; everything is
resolved once in ``Codec.__init__`` so ``encode``/``decode`` do only the per-frame work.

Receive rule (per message, AUTOSAR E2E P11 counter 0..14, ``delta = (counter - last) mod 15``):

* exact DLC, else ``length``; unknown id ``unknown_id``; an id this node does not receive ``not_rx``;
* E2E check (CRC over data id + payload, counter 15 invalid) failed: ``crc`` (AUTOSAR ERROR);
* ``delta == 0``: ``counter_repeat`` (REPEATED: a duplicated, stale or replayed frame; counter not taken);
* ``1 <= delta <= MaxDeltaCounter``: passed (OK, or OKSOMELOST with ``delta - 1`` frames counted as lost);
* ``delta > MaxDeltaCounter``: ``counter_jump`` (WRONGSEQUENCE); its counter is taken as the new reference,
  as AUTOSAR P11 does, so a sender that restarted is in sequence again from its next frame;
* the first frame of a message (or the first after ``resync``) passes with any valid counter;
* a frame that passed E2E but carries a value outside its signal's DBC [min|max] (e.g. gear 6): ``range``
  (its counter is taken: the frame was transported correctly, its content is implausible).

A rejected frame's values are never used. Whether a passed frame's are is the call of the message's E2E
state machine (``hilbus.bus.e2e``, run by the receive supervision), fed with the passed frames and the
counter rejections (``SEQUENCE_FAILURES``); it refuses frames while INIT/INVALID as ``e2e_invalid``.
The node's contract id (``hilbus.bus.dbc.contract_id``) is computed here too: the runtime sends it in the
node's contract id message, and the receive supervision compares the peer's.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import can
from cantools.database import DecodeError, Message
from cantools.database.conversion import IdentityConversion, LinearConversion, NamedSignalConversion
from e2e.p11 import e2e_p11_check, e2e_p11_protect

from hilbus.bus.dbc import (
    DEFAULT_DBC,
    DbcError,
    MessageSpec,
    check_contract,
    contract_id,
    declared_bitrate,
    load_dbc,
    message_spec,
)
from hilbus.bus.secoc import (
    EARLY_AFTER_FAILURES,
    KEY_ENV,
    NO_CHALLENGE,
    Challenges,
    Mac,
    RxFreshness,
    SecOCKeyError,
    fingerprint,
    load_key,
)
from hilbus.contract.messages import CONTRACT_ID_MESSAGES

REJECT_REASONS: tuple[str, ...] = (
    "unknown_id",
    "length",
    "crc",
    "counter_repeat",
    "counter_jump",
    "range",
    "not_rx",
    "e2e_invalid",
    "mac",
    "replay",
)
#: the rejections that say the real sender's sequence is disturbed (fed to the message's E2E state machine).
#: A frame failing its CRC or length carries no counter to trust: it is dropped and counted, not judged.
#: An authenticated frame failing its MAC (``mac``) or replaying an old freshness value (``replay``) is
#: another sender's: fed as a failure too.
SEQUENCE_FAILURES: frozenset[str] = frozenset(("counter_repeat", "counter_jump", "mac", "replay"))
P11_COUNTER_MODULO = 15  #: E2E P11 alive counter runs 0..14
RANGE_EPS = 1e-9  #: relative slack of the [min|max] check (scaled raw values are floats)


@dataclass(frozen=True, slots=True)
class Decoded:
    """A frame that passed every check."""

    name: str
    signals: dict[str, float]  #: application signals, physical units of the DBC (counter/CRC excluded)
    counter: int
    timestamp: float
    lost: int = 0  #: frames missing before this one, inferred from the counter
    raw: bytes | None = None  #: an authenticated frame decoded with ``sequence=False``: its bytes, for ``sequence``


@dataclass(frozen=True, slots=True)
class Rejected:
    """A frame that failed a check; ``reason`` is one of :data:`REJECT_REASONS`."""

    reason: str
    frame_id: int
    name: str | None = None  #: message name when the id is in the DBC


#: how a signal's raw value is scaled, as cantools does it: round(v) / raw, round((v - offset) / scale) /
#: raw * scale + offset, or the conversion's own methods (LinearIntegerConversion's exact divmod)
_IDENTITY, _LINEAR, _METHOD = 0, 1, 2
#: one application signal of a plain little-endian message: name, start bit, bit length, signed, kind, scale,
#: offset and the cantools conversion (for _METHOD)
_Field = tuple[str, int, int, bool, int, float, float, Any]


def _field(sig: Any) -> _Field | None:
    """The shift-and-mask form of a cantools signal, or None when only cantools can code it (big-endian,
    float, multiplexed)."""
    conv = sig.conversion
    if isinstance(conv, NamedSignalConversion):  # choices are not decoded here: its plain scaling
        conv = conv._conversion
    if sig.byte_order != "little_endian" or conv.is_float or sig.multiplexer_ids or sig.is_multiplexer:
        return None
    kind = _IDENTITY if type(conv) is IdentityConversion else _LINEAR if type(conv) is LinearConversion else _METHOD
    return (sig.name, sig.start, sig.length, bool(sig.is_signed), kind, conv.scale, conv.offset, conv)


def _fields(spec: MessageSpec, message: Message) -> tuple[_Field, ...] | None:
    """The application signals of ``message`` in its signal order, for the fast path; None if a signal,
    its E2E CRC (byte 0) or its counter (low nibble of byte 1, 4 bits, raw = value) does not fit it."""
    fields = []
    for sig in message.signals:
        f = _field(sig)
        if f is None:
            return None
        if sig.name in (spec.crc_signal, spec.counter_signal):
            if f[4] != _IDENTITY or f[3] or (f[1], f[2]) != ((0, 8) if sig.name == spec.crc_signal else (8, 4)):
                return None
            continue
        fields.append(f)
    return None if message.is_container or message.is_multiplexed() else tuple(fields)


def _pack(fields: tuple[_Field, ...], values: Mapping[str, float]) -> int | None:
    """The payload (as an integer, bit i of byte j at 8 j + i) of ``values``; None if a raw value does not fit
    its bits (cantools then decides, as before)."""
    payload = 0
    for name, start, length, signed, kind, scale, offset, conv in fields:
        v = values[name]
        raw = (
            round(v)
            if kind == _IDENTITY
            else round((v - offset) / scale)
            if kind == _LINEAR
            else conv.numeric_scaled_to_raw(v)
        )
        if signed and raw < 0:
            raw += 1 << length
            if raw < 1 << (length - 1):
                return None
        elif raw < 0 or raw >> (length - 1 if signed else length):
            return None
        payload |= raw << start
    return payload


def _unpack(fields: tuple[_Field, ...], payload: int) -> dict[str, float]:
    """The application signals of a payload (as from ``int.from_bytes(data, "little")``), scaled as cantools
    scales them (choices undecoded)."""
    values: dict[str, float] = {}
    for name, start, length, signed, kind, scale, offset, conv in fields:
        raw = (payload >> start) & ((1 << length) - 1)
        if signed and raw >> (length - 1):
            raw -= 1 << length
        values[name] = (
            raw if kind == _IDENTITY else raw * scale + offset if kind == _LINEAR else conv.raw_to_scaled(raw, False)
        )
    return values


class _Layout:
    """Per-message pre-resolved state (mutable: the TX counter / RX last counter live here)."""

    __slots__ = (
        "challenge_start",
        "clamp",
        "counter",
        "counter_name",
        "crc_name",
        "app_fields",
        "fields",
        "freshness",
        "hidden",
        "is_rx",
        "last_rx_counter",
        "auth_id",
        "mac",
        "message",
        "spec",
        "template",
        "tx_count",
    )

    def __init__(self, spec: MessageSpec, message: Message, is_rx: bool) -> None:
        self.spec = spec
        self.message = message
        #: the signals that are not application signals (E2E header, SecOC MAC and challenge)
        self.hidden = (spec.crc_signal, spec.counter_signal) + tuple(
            n for n in (spec.secoc.mac_signal if spec.secoc else "", spec.challenge_signal) if n
        )
        self.template = {**dict.fromkeys(self.hidden, 0), **spec.initial}
        self.clamp = tuple((n, spec.minimum[n], spec.maximum[n]) for n in spec.signals)
        self.counter = 0
        self.last_rx_counter: int | None = None
        self.crc_name = spec.crc_signal
        self.counter_name = spec.counter_signal
        self.is_rx = is_rx
        #: the message's signals for shift-and-mask coding (bit-identical to cantools), or None: cantools;
        #: the application signals among them (what a decode returns)
        self.fields = _fields(spec, message)
        self.app_fields = None if self.fields is None else tuple(f for f in self.fields if f[0] not in self.hidden)
        self.mac: Mac | None = None  #: SecOC: the message's MAC (TX and RX)
        self.freshness: RxFreshness | None = None  #: SecOC RX: the receiver's freshness state
        self.tx_count = 0  #: SecOC TX: frames sent under the current challenge
        self.auth_id = 0  #: SecOC: the message's SecOCDataID
        sig = message.get_signal_by_name(spec.challenge_signal) if spec.challenge_signal else None
        self.challenge_start = sig.start if sig is not None else -1


class Codec:
    """Encoder/decoder for one node ("ECU" or "PLANT"): TX counters, RX counter checks, E2E CRC."""

    def __init__(
        self, node: str, dbc: Path | str = DEFAULT_DBC, key: bytes | None = None, *, listener: bool = False
    ) -> None:
        """``listener``: a passive reader of a capture (the report, a monitor), never a sender: without a key
        its SecOC messages decode with their MACs unverified (``secoc_unverified`` names them) instead of
        refusing to start; SecOC authenticates, it does not encrypt."""
        path = Path(dbc)
        db = load_dbc(path)
        nodes = [n.name for n in db.nodes]
        if node not in nodes:
            raise DbcError(f"node {node!r} is not in DBC {path} (nodes: {', '.join(nodes)})")
        self.node = node
        self.dbc_path = path
        self.bitrate: int | None = declared_bitrate(db)
        self.tx: dict[str, MessageSpec] = {}
        self.rx: dict[str, MessageSpec] = {}
        self.specs: dict[str, MessageSpec] = {}
        self._by_name: dict[str, _Layout] = {}
        self._by_id: dict[tuple[int, bool], _Layout] = {}
        for msg in db.messages:
            spec = message_spec(db, msg, path)
            is_rx = node in spec.receivers and spec.sender != node
            layout = _Layout(spec, msg, is_rx)
            self.specs[spec.name] = spec
            self._by_name[spec.name] = layout
            self._by_id[(spec.frame_id, spec.is_extended_id)] = layout
            if spec.sender == node:
                self.tx[spec.name] = spec
            elif is_rx:
                self.rx[spec.name] = spec
        check_contract(db, self.specs, path)
        self.own_ids: frozenset[int] = frozenset(s.frame_id for s in self.tx.values())  #: 11-bit ids it sends
        self.own_names: dict[int, str] = {s.frame_id: n for n, s in self.tx.items() if not s.is_extended_id}
        self.contract_id: int = contract_id(db, self.specs)  #: what the peer's DBC must hash to
        #: (message, signal) carrying this node's contract id, and the peer's
        self.contract_tx: tuple[str, str] | None = CONTRACT_ID_MESSAGES.get(node)
        peers = [v for n, v in CONTRACT_ID_MESSAGES.items() if n != node and v[0] in self.rx]
        self.contract_rx: tuple[str, str] | None = peers[0] if peers else None
        self.challenges: Challenges | None = None  #: SecOC receiver: the challenges this node issues
        self.challenge = NO_CHALLENGE  #: SecOC sender: the peer's latest challenge
        self.key_fingerprint: str | None = None  #: SecOC: a hash of the key's hash (the key is never shown)
        self._freshness: list[RxFreshness] = []  #: SecOC: the receiver state of each authenticated RX message
        self.secoc_unverified: tuple[str, ...] = ()  #: listener without a key: the messages whose MAC is not checked
        self._setup_secoc(key, listener)

    def _setup_secoc(self, key: bytes | None, listener: bool = False) -> None:
        """SecOC for the authenticated messages this node sends or receives: the key (``key``, else
        ``AMT_SECOC_KEY``; none is a DbcError, or for a listener unverified MACs) and one MAC per message,
        freshness state per RX one."""
        secured = [
            (lay, config)
            for lay in self._by_name.values()
            if (config := lay.spec.secoc) is not None and (lay.is_rx or lay.spec.sender == self.node)
        ]
        if not secured:
            return
        try:
            key = key if key is not None else load_key(None)
        except SecOCKeyError as exc:
            raise DbcError(str(exc)) from None
        if key is None and listener:
            self.secoc_unverified = tuple(lay.spec.name for lay, _ in secured if lay.is_rx)
            return
        if key is None:
            names = ", ".join(lay.spec.name for lay, _ in secured)
            raise DbcError(
                f"DBC {self.dbc_path} enables SecOC on {names}: give the key with --secoc-key FILE (32 hex "
                f"digits) or {KEY_ENV}; it is never read from the code or the DBC"
            )
        self.key_fingerprint = fingerprint(key)
        challenges = None
        for lay, config in secured:
            lay.mac = mac = Mac(key, config.mac_bits)
            lay.auth_id = config.data_id
            challenges = challenges or Challenges(mac)
            if lay.is_rx:
                lay.freshness = RxFreshness(mac, challenges, config.data_id)
                self._freshness.append(lay.freshness)
        self.challenges = challenges

    def contract_id_in(self, data: bytes) -> int | None:
        """The contract id that a payload of this node's own contract-id message carries (None if it has none
        or the payload does not decode): how a second node of this kind on the bus is recognised."""
        if self.contract_tx is None:
            return None
        name, signal = self.contract_tx
        try:
            values = self._by_name[name].message.decode(data, decode_choices=False, scaling=False)
        except (ValueError, KeyError, IndexError, DecodeError):
            return None
        value = values.get(signal) if isinstance(values, dict) else None
        return int(value) if isinstance(value, int | float) else None

    # --- send -------------------------------------------------------------------------------------
    def encode(self, name: str, signals: Mapping[str, float], timestamp: float | None = None) -> can.Message:
        """Frame for TX message ``name``: signals saturated to [min|max], missing ones at their start
        value (keys that are not its signals are ignored), alive counter filled and advanced, E2E P11 CRC
        computed by autosar-e2e. ``timestamp`` defaults to ``time.time()``."""
        layout = self._by_name.get(name)
        if layout is None or layout.spec.sender != self.node:
            raise KeyError(f"{name!r} is not a message {self.node} transmits (TX: {', '.join(self.tx)})")
        values = dict(layout.template)
        for sig, lo, hi in layout.clamp:
            v = signals.get(sig)
            if v is None:
                continue
            if v < lo:
                v = lo
            elif v > hi:
                v = hi
            elif v != v:  # noqa: PLR0124  (NaN: the only value not equal to itself)
                raise ValueError(f"{name}.{sig} is NaN")
            values[sig] = v
        mac = layout.mac
        counter = layout.counter if mac is None else layout.tx_count % P11_COUNTER_MODULO
        values[layout.counter_name] = counter
        layout.counter = (counter + 1) % P11_COUNTER_MODULO
        if layout.challenge_start >= 0 and self.challenges is not None:
            values[layout.spec.challenge_signal] = self.challenges.issue()
        payload = None if layout.fields is None else _pack(layout.fields, values)
        if payload is None:
            data = bytearray(layout.message.encode(values, scaling=True, padding=False, strict=False))
        else:
            data = bytearray((payload | counter << 8).to_bytes(layout.spec.length, "little"))
        if mac is not None:
            n = mac.nbytes
            data[-n:] = mac.tag(layout.auth_id, data[1:-n], self.challenge, layout.tx_count)
            layout.tx_count += 1
        e2e_p11_protect(data, layout.spec.data_id, increment_counter=False)
        return can.Message(
            timestamp=time.time() if timestamp is None else timestamp,
            arbitration_id=layout.spec.frame_id,
            is_extended_id=layout.spec.is_extended_id,
            dlc=layout.spec.length,
            data=data,
            is_rx=False,
        )

    def early_challenge(self) -> bool:
        """Once per cycle (the endpoint asks): True if this node should send its challenge message now, out
        of its period, because an authenticated message keeps failing its MAC (``hilbus.bus.secoc``)."""
        challenges = self.challenges
        if challenges is None or not self._freshness:
            return False
        return challenges.early(any(f.failures >= EARLY_AFTER_FAILURES for f in self._freshness))

    def own(self, msg: can.Message) -> bool:
        """True if this node transmits ``msg``'s id (udp_multicast echoes a node's own frames)."""
        return msg.arbitration_id in self.own_ids and not msg.is_extended_id

    # --- receive ----------------------------------------------------------------------------------
    def damaged(self, msg: can.Message) -> Rejected | None:
        """The reason an RX frame is unusable whatever its sequence (id, length, E2E CRC), or None. For a
        transport layer that groups frames before they are decoded; touches no counter state."""
        layout = self._by_id.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if layout is None or msg.is_error_frame:
            return Rejected("unknown_id", msg.arbitration_id)
        spec = layout.spec
        if not layout.is_rx:
            return Rejected("not_rx", msg.arbitration_id, spec.name)
        data = msg.data
        if msg.is_remote_frame or data is None or len(data) != spec.length:
            return Rejected("length", msg.arbitration_id, spec.name)
        if not e2e_p11_check(data if isinstance(data, bytearray) else bytearray(data), spec.data_id):
            return Rejected("crc", msg.arbitration_id, spec.name)
        return None

    def decode(self, msg: can.Message, sequence: bool = True) -> Decoded | Rejected:
        """Check and decode a received frame; never raises for any payload.

        ``sequence=False`` checks id, length, CRC and range but not the alive counter, and leaves the
        counter state alone: for protocol markers whose retransmissions repeat their counter on purpose."""
        frame_id = msg.arbitration_id
        layout = self._by_id.get((frame_id, bool(msg.is_extended_id)))
        if layout is None or msg.is_error_frame:
            return Rejected("unknown_id", frame_id)
        spec = layout.spec
        if not layout.is_rx:
            return Rejected("not_rx", frame_id, spec.name)
        data = msg.data
        if msg.is_remote_frame or data is None or len(data) != spec.length:
            return Rejected("length", frame_id, spec.name)
        if not isinstance(data, bytearray):
            data = bytearray(data)
        if not e2e_p11_check(data, spec.data_id):
            return Rejected("crc", frame_id, spec.name)
        counter = data[1] & 0x0F
        lost = 0
        raw = None
        if sequence:
            freshness = layout.freshness
            seq = self._advance(layout, counter) if freshness is None else self._authenticate(layout, freshness, data)
            if isinstance(seq, Rejected):
                return seq
            lost = seq
        elif layout.freshness is not None:
            raw = bytes(data)
        values = self._values(layout, data)
        for sig, lo, hi in layout.clamp:
            v = values[sig]
            if v < lo - RANGE_EPS * (1.0 + abs(lo)) or v > hi + RANGE_EPS * (1.0 + abs(hi)):
                return Rejected("range", frame_id, spec.name)
        if layout.challenge_start >= 0:
            self._adopt((int.from_bytes(data, "little") >> layout.challenge_start) & 0xFFFF)
        return Decoded(spec.name, values, counter, msg.timestamp, lost, raw)

    def _adopt(self, challenge: int) -> None:
        """SecOC sender: the peer's new challenge; the authenticated messages' counts start again under it, at
        their next E2E counter value (0..14), so the alive counter runs on without a jump."""
        if challenge != self.challenge:
            self.challenge = challenge
            for layout in self._by_name.values():
                layout.tx_count %= P11_COUNTER_MODULO

    def _authenticate(self, layout: _Layout, freshness: RxFreshness, data: bytes | bytearray) -> Rejected | int:
        """The receive rule's counter part for an authenticated message: the MAC under the next fresh FV
        (``hilbus.bus.secoc``; a failure touches no counter state), then the E2E counter step as for any
        message (``_advance``); the frames lost."""
        spec = layout.spec
        counter = data[1] & 0x0F
        got = freshness.check(data, counter)
        if isinstance(got, str):
            return Rejected(got, spec.frame_id, spec.name)
        return self._advance(layout, counter)

    @staticmethod
    def _values(layout: _Layout, data: bytearray) -> dict[str, float]:
        """The application signals of a plain message (no container, no multiplexing), choices undecoded."""
        if layout.app_fields is not None:
            return _unpack(layout.app_fields, int.from_bytes(data, "little"))
        values = cast("dict[str, float]", layout.message.decode(cast(bytes, data), decode_choices=False, scaling=True))
        for name in layout.hidden:
            del values[name]
        return values

    def _advance(self, layout: _Layout, counter: int) -> Rejected | int:
        """The receive rule's counter part, the one place it lives: the frames lost and the counter taken,
        or the rejection (a repeat: counter not taken; a jump: counter taken as the new reference)."""
        spec = layout.spec
        last = layout.last_rx_counter
        lost = 0
        if last is not None:
            delta = (counter - last) % P11_COUNTER_MODULO
            if delta == 0:
                return Rejected("counter_repeat", spec.frame_id, spec.name)
            if delta > spec.max_delta_counter:
                layout.last_rx_counter = counter
                return Rejected("counter_jump", spec.frame_id, spec.name)
            lost = delta - 1
        layout.last_rx_counter = counter
        return lost

    def sequence(self, decoded: Decoded) -> Decoded | Rejected:
        """The counter check of a frame decoded with ``sequence=False``: what ``decode`` would have returned.
        Lets a transport layer decode frames as they arrive and check their order once a step is complete."""
        layout = self._by_name[decoded.name]
        if layout.freshness is not None and decoded.raw is not None:
            lost = self._authenticate(layout, layout.freshness, decoded.raw)
        else:
            lost = self._advance(layout, decoded.counter)
        if isinstance(lost, Rejected):
            return lost
        if lost or decoded.raw is not None:
            return Decoded(decoded.name, decoded.signals, decoded.counter, decoded.timestamp, lost)
        return decoded

    def resync(self, name: str | None = None) -> None:
        """Forget the last received counter (of ``name``, or of all messages): the next frame is accepted
        as a first frame. Call it after a receive timeout."""
        for layout in self._by_name.values() if name is None else (self._by_name[name],):
            layout.last_rx_counter = None

    # --- helpers ----------------------------------------------------------------------------------
    def quantize(self, name: str, signals: Mapping[str, float]) -> dict[str, float]:
        """The values ``signals`` take after one trip through message ``name`` (saturation + resolution);
        no counter is advanced."""
        layout = self._by_name[name]
        msg = layout.message
        values = dict(layout.template)
        for sig, lo, hi in layout.clamp:
            if sig in signals:
                values[sig] = min(max(signals[sig], lo), hi)
        out = cast(
            "dict[str, float]",
            msg.decode(
                msg.encode(values, scaling=True, padding=False, strict=False), decode_choices=False, scaling=True
            ),
        )
        return {k: out[k] for k in layout.spec.signals}

    def initial_values(self) -> dict[str, dict[str, float]]:
        """Start values (GenSigStartValue) of every message's application signals."""
        return {name: dict(spec.initial) for name, spec in self.specs.items()}
