"""DBC codec for one node: cantools for the signal layout, autosar-e2e for the E2E profile 11 CRC.

The roles of the counter and CRC signals, the E2E profile, data id and maximum counter delta come from
DBC attributes (``SigType``, ``E2EProfile``, ``E2EDataID``, ``E2EMaxDeltaCounter``), never from names.
Everything is resolved once in ``Codec.__init__`` so ``encode``/``decode`` do only the per-frame work.

Receive rule (per message, AUTOSAR E2E P11 counter 0..14, ``delta = (counter - last) mod 15``):

* exact DLC, else ``length``; unknown id ``unknown_id``; an id this node does not receive ``not_rx``;
* E2E check (CRC over data id + payload, counter 15 invalid) failed: ``crc``;
* ``delta == 0``: ``counter_repeat`` (a duplicated or stale frame: values not used);
* ``1 <= delta <= MaxDeltaCounter``: accepted, ``delta - 1`` frames counted as lost;
* ``delta > MaxDeltaCounter``: accepted (the CRC is good, so the data is real; AUTOSAR would report
  WRONGSEQUENCE and resynchronise) with ``Decoded.jump`` set so the caller counts it, or rejected as
  ``counter_jump`` with ``Codec(..., reject_counter_jumps=True)``;
* the first frame of a message (or the first after ``resync``) is accepted with any valid counter;
* a frame that passed E2E but carries a value outside its signal's DBC [min|max] (e.g. gear 6): ``range``
  (its counter is taken: the frame was transported correctly, its content is implausible).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools
from e2e.p11 import e2e_p11_check, e2e_p11_protect

import hilbus


def _contract_file() -> Path:
    """The bus contract: ``hilbus/dbc/amt.dbc`` inside an installed wheel (setup.py's build step puts the
    checkout's dbc/amt.dbc there), else the checkout's own dbc/amt.dbc (an editable install, a source tree)."""
    package = Path(hilbus.__file__).resolve().parent
    shipped = package / "dbc" / "amt.dbc"
    return shipped if shipped.is_file() else package.parent / "dbc" / "amt.dbc"


DEFAULT_DBC: Path = _contract_file()

REJECT_REASONS: tuple[str, ...] = ("unknown_id", "length", "crc", "counter_repeat", "counter_jump", "range",
                                   "not_rx")
P11_COUNTER_MODULO = 15  #: E2E P11 alive counter runs 0..14
RANGE_EPS = 1e-9         #: relative slack of the [min|max] check (scaled raw values are floats)


class DbcError(Exception):
    """The DBC file is unreadable or breaks the contract (message is one line)."""


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """What a node needs to know about one DBC message."""

    name: str
    frame_id: int
    length: int                      #: exact DLC in bytes
    cycle_time_s: float | None       #: GenMsgCycleTime [s]; None if the message is not cyclic
    send_type: str                   #: GenMsgSendType by name ("Cyclic", "OnEvent", ...)
    data_id: int                     #: E2E data id (16 bit)
    sender: str
    receivers: frozenset[str]
    signals: tuple[str, ...]         #: application signals (counter and CRC excluded)
    initial: Mapping[str, float] = field(hash=False)  #: GenSigStartValue, physical, per application signal
    minimum: Mapping[str, float] = field(hash=False)  #: physical [min] per application signal
    maximum: Mapping[str, float] = field(hash=False)  #: physical [max] per application signal
    max_delta_counter: int = 2       #: E2EMaxDeltaCounter
    timeout_s: float | None = None   #: GenMsgTimeoutTime [s]: receive deadline; None = no deadline
    timeout_action: str = "hold"     #: RxTimeoutAction past the deadline: "hold" (last valid value) or "replace"
    counter_signal: str = ""
    crc_signal: str = ""
    is_extended_id: bool = False


@dataclass(frozen=True, slots=True)
class Decoded:
    """A frame that passed every check."""

    name: str
    signals: dict[str, float]  #: application signals, physical units of the DBC (counter/CRC excluded)
    counter: int
    timestamp: float
    lost: int = 0              #: frames missing before this one, inferred from the counter
    jump: bool = False         #: counter advanced by more than MaxDeltaCounter (accepted, count it)


@dataclass(frozen=True, slots=True)
class Rejected:
    """A frame that failed a check; ``reason`` is one of :data:`REJECT_REASONS`."""

    reason: str
    frame_id: int
    name: str | None = None    #: message name when the id is in the DBC


class _Layout:
    """Per-message pre-resolved state (mutable: the TX counter / RX last counter live here)."""

    __slots__ = (
        "clamp",
        "counter",
        "counter_name",
        "crc_name",
        "is_rx",
        "last_rx_counter",
        "message",
        "spec",
        "template",
    )

    def __init__(self, spec: MessageSpec, message: cantools.database.Message, is_rx: bool) -> None:
        self.spec = spec
        self.message = message
        self.template = {spec.crc_signal: 0, spec.counter_signal: 0, **spec.initial}
        self.clamp = tuple((n, spec.minimum[n], spec.maximum[n]) for n in spec.signals)
        self.counter = 0
        self.last_rx_counter: int | None = None
        self.crc_name = spec.crc_signal
        self.counter_name = spec.counter_signal
        self.is_rx = is_rx


def _attr(obj: object, db: cantools.database.Database, name: str) -> object:
    """Attribute value of a message/signal, enum values by name, falling back to BA_DEF_DEF_."""
    attrs = obj.dbc.attributes if obj.dbc is not None else {}
    definitions = db.dbc.attribute_definitions
    if name in attrs:
        attribute = attrs[name]
        value = attribute.value
        choices = attribute.definition.choices
    else:
        definition = definitions.get(name)
        if definition is None:
            return None
        value = definition.default_value
        choices = definition.choices
    if choices and isinstance(value, int) and 0 <= value < len(choices):
        return choices[value]
    return value


def load_dbc(path: Path | str = DEFAULT_DBC) -> cantools.database.Database:
    """Load ``path`` with cantools in strict mode; DbcError with a one-line reason otherwise."""
    path = Path(path)
    try:
        return cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except FileNotFoundError:
        raise DbcError(f"DBC file {path} not found: pass an existing file (the contract is {DEFAULT_DBC})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DbcError(f"cannot read DBC file {path}: {exc}; check the path and permissions") from None
    except Exception as exc:  # cantools raises several parser/strict-mode exception types
        reason = " ".join(str(exc).split())
        raise DbcError(f"invalid DBC file {path}: {reason}; fix it or use {DEFAULT_DBC}") from None


def _message_spec(db: cantools.database.Database, msg: cantools.database.Message, path: Path) -> MessageSpec:
    """Validate one message against the contract (E2E P11 header, Intel integer signals) and describe it."""
    where = f"DBC {path}: message {msg.name}"
    profile = _attr(msg, db, "E2EProfile")
    if profile != "P11":
        raise DbcError(f"{where} has E2EProfile {profile!r}; every message must declare \"P11\"")
    data_id = _attr(msg, db, "E2EDataID")
    max_delta = _attr(msg, db, "E2EMaxDeltaCounter")
    send_type = msg.send_type
    if send_type is None or msg.dbc is None or "GenMsgCycleTime" not in msg.dbc.attributes:
        raise DbcError(f"{where} lacks GenMsgCycleTime/GenMsgSendType attributes; declare both")
    counter = crc = ""
    app: list[str] = []
    initial: dict[str, float] = {}
    minimum: dict[str, float] = {}
    maximum: dict[str, float] = {}
    for sig in msg.signals:
        if sig.byte_order != "little_endian" or sig.is_float or sig.is_multiplexer or sig.multiplexer_ids:
            raise DbcError(f"{where}: signal {sig.name} must be a plain Intel (little-endian) integer signal")
        role = _attr(sig, db, "SigType")
        if role == "MessageCounter":
            if (sig.start, sig.length) != (8, 4) or counter:
                raise DbcError(f"{where}: one counter, at 8|4 (E2E P11 header), expected; got {sig.name}")
            counter = sig.name
        elif role == "MessageChecksum":
            if (sig.start, sig.length) != (0, 8) or crc:
                raise DbcError(f"{where}: one CRC, at 0|8 (E2E P11 header), expected; got {sig.name}")
            crc = sig.name
        else:
            app.append(sig.name)
            raw_lo, raw_hi = (-(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1) if sig.is_signed else (
                0, (1 << sig.length) - 1)
            lo = sig.minimum if sig.minimum is not None else sig.conversion.raw_to_scaled(raw_lo, False)
            hi = sig.maximum if sig.maximum is not None else sig.conversion.raw_to_scaled(raw_hi, False)
            if not raw_lo <= round((lo - sig.offset) / sig.scale) <= round((hi - sig.offset) / sig.scale) <= raw_hi:
                raise DbcError(f"{where}: signal {sig.name} [{lo}|{hi}] does not fit its {sig.length} bits")
            minimum[sig.name], maximum[sig.name] = float(lo), float(hi)
            if sig.raw_initial is not None:
                initial[sig.name] = sig.conversion.raw_to_scaled(sig.raw_initial, False)
            else:
                initial[sig.name] = min(max(0.0, minimum[sig.name]), maximum[sig.name])
    if not counter or not crc:
        raise DbcError(f"{where} needs one SigType \"MessageCounter\" and one \"MessageChecksum\" signal")
    cycle_ms = msg.cycle_time
    timeout_ms = _attr(msg, db, "GenMsgTimeoutTime")
    action = str(_attr(msg, db, "RxTimeoutAction") or "Hold").lower()
    if action not in ("hold", "replace"):
        raise DbcError(f"{where} has RxTimeoutAction {action!r}; use \"Hold\" or \"Replace\"")
    timeout_s = float(timeout_ms) / 1000.0 if timeout_ms else None
    if timeout_s is not None and cycle_ms and timeout_s < cycle_ms / 1000.0:
        raise DbcError(f"{where}: GenMsgTimeoutTime {timeout_ms} ms is shorter than its cycle time {cycle_ms} ms; "
                       f"declare at least one cycle (typically 3)")
    return MessageSpec(
        name=msg.name, frame_id=msg.frame_id, length=msg.length,
        cycle_time_s=cycle_ms / 1000.0 if cycle_ms else None, send_type=str(send_type),
        data_id=int(data_id), sender=msg.senders[0] if msg.senders else "",
        receivers=frozenset(msg.receivers), signals=tuple(app), initial=initial,
        minimum=minimum, maximum=maximum, max_delta_counter=int(max_delta),
        counter_signal=counter, crc_signal=crc, is_extended_id=msg.is_extended_frame,
        timeout_s=timeout_s, timeout_action=action,
    )


def message_specs(dbc: Path | str = DEFAULT_DBC) -> dict[str, MessageSpec]:
    """Every message of ``dbc`` as a :class:`MessageSpec`, validated against the contract."""
    db = load_dbc(dbc)
    return {m.name: _message_spec(db, m, Path(dbc)) for m in db.messages}


class Codec:
    """Encoder/decoder for one node ("ECU" or "PLANT"): TX counters, RX counter checks, E2E CRC."""

    def __init__(self, node: str, dbc: Path | str = DEFAULT_DBC, *, reject_counter_jumps: bool = False) -> None:
        path = Path(dbc)
        db = load_dbc(path)
        nodes = [n.name for n in db.nodes]
        if node not in nodes:
            raise DbcError(f"node {node!r} is not in DBC {path} (nodes: {', '.join(nodes)})")
        self.node = node
        self.dbc_path = path
        self.database = db
        self.bitrate: int | None = db.dbc.attributes["Baudrate"].value if "Baudrate" in db.dbc.attributes else None
        self.reject_counter_jumps = reject_counter_jumps
        self.tx: dict[str, MessageSpec] = {}
        self.rx: dict[str, MessageSpec] = {}
        self.specs: dict[str, MessageSpec] = {}
        self._by_name: dict[str, _Layout] = {}
        self._by_id: dict[tuple[int, bool], _Layout] = {}
        self._own_ids: frozenset[int] = frozenset()
        for msg in db.messages:
            spec = _message_spec(db, msg, path)
            is_rx = node in spec.receivers and spec.sender != node
            layout = _Layout(spec, msg, is_rx)
            self.specs[spec.name] = spec
            self._by_name[spec.name] = layout
            self._by_id[(spec.frame_id, spec.is_extended_id)] = layout
            if spec.sender == node:
                self.tx[spec.name] = spec
            elif is_rx:
                self.rx[spec.name] = spec
        self._own_ids = frozenset(s.frame_id for s in self.tx.values())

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
        counter = layout.counter
        values[layout.counter_name] = counter
        layout.counter = (counter + 1) % P11_COUNTER_MODULO
        data = bytearray(layout.message.encode(values, scaling=True, padding=False, strict=False))
        e2e_p11_protect(data, layout.spec.data_id, increment_counter=False)
        return can.Message(
            timestamp=time.time() if timestamp is None else timestamp,
            arbitration_id=layout.spec.frame_id, is_extended_id=layout.spec.is_extended_id,
            dlc=layout.spec.length, data=data, is_rx=False,
        )

    def own(self, msg: can.Message) -> bool:
        """True if this node transmits ``msg``'s id (udp_multicast echoes a node's own frames)."""
        return msg.arbitration_id in self._own_ids and not msg.is_extended_id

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
        jump = False
        if sequence:
            seq = self._advance(layout, counter)
            if isinstance(seq, Rejected):
                return seq
            lost, jump = seq
        values = layout.message.decode(data, decode_choices=False, scaling=True)
        del values[layout.counter_name]
        del values[layout.crc_name]
        for sig, lo, hi in layout.clamp:
            v = values[sig]
            if v < lo - RANGE_EPS * (1.0 + abs(lo)) or v > hi + RANGE_EPS * (1.0 + abs(hi)):
                return Rejected("range", frame_id, spec.name)
        return Decoded(spec.name, values, counter, msg.timestamp, lost, jump)

    def _advance(self, layout: _Layout, counter: int) -> Rejected | tuple[int, bool]:
        """The receive rule's counter part, the one place it lives: (frames lost, jump) and the counter taken,
        or the rejection (a repeat; a jump when those are rejected)."""
        spec = layout.spec
        last = layout.last_rx_counter
        lost, jump = 0, False
        if last is not None:
            delta = (counter - last) % P11_COUNTER_MODULO
            if delta == 0:
                return Rejected("counter_repeat", spec.frame_id, spec.name)
            if delta > spec.max_delta_counter:
                if self.reject_counter_jumps:
                    layout.last_rx_counter = counter
                    return Rejected("counter_jump", spec.frame_id, spec.name)
                jump = True
            lost = delta - 1
        layout.last_rx_counter = counter
        return lost, jump

    def sequence(self, decoded: Decoded) -> Decoded | Rejected:
        """The counter check of a frame decoded with ``sequence=False``: what ``decode`` would have returned.
        Lets a transport layer decode frames as they arrive and check their order once a step is complete."""
        seq = self._advance(self._by_name[decoded.name], decoded.counter)
        if isinstance(seq, Rejected):
            return seq
        lost, jump = seq
        if lost or jump:
            return Decoded(decoded.name, decoded.signals, decoded.counter, decoded.timestamp, lost, jump)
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
        msg = self._by_name[name].message
        layout = self._by_name[name]
        values = dict(layout.template)
        for sig, lo, hi in layout.clamp:
            if sig in signals:
                values[sig] = min(max(signals[sig], lo), hi)
        out = msg.decode(msg.encode(values, scaling=True, padding=False, strict=False),
                         decode_choices=False, scaling=True)
        return {k: out[k] for k in layout.spec.signals}

    def resolution(self, name: str, signal: str) -> float:
        """Physical size of one LSB of ``name.signal``."""
        return float(self._by_name[name].message.get_signal_by_name(signal).scale)

    def initial_values(self) -> dict[str, dict[str, float]]:
        """Start values (GenSigStartValue) of every message's application signals."""
        return {name: dict(spec.initial) for name, spec in self.specs.items()}
