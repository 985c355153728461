"""The contract file: dbc/amt.dbc read with cantools (strict), checked, and described per message.

What a node needs of a message comes from the DBC's attributes, never from names: the E2E roles
(``SigType``, ``E2EProfile``, ``E2EDataID``, ``E2EMaxDeltaCounter``), the period (``GenMsgCycleTime``,
``GenMsgSendType``), the receive deadline (``GenMsgTimeoutTime``) and what a receiver uses past it
(``RxTimeoutAction`` Hold/Replace). :func:`message_spec` turns each message into a :class:`MessageSpec`;
every way a file breaks the contract is a :class:`DbcError` of one line naming the file, the message
and the fix. The codec (``hilbus.bus.codec``) and the bus-load report build on these.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cantools
from cantools.database import Database, Message, Signal

from hilbus.contract.messages import CONTRACT_MESSAGES, SENDERS
from hilbus.contract.needs import CHALLENGE_MESSAGE, SECOC_MESSAGES, SIGNAL_NEEDS


def _contract_file() -> Path:
    """The bus contract: ``hilbus/dbc/amt.dbc`` inside an installed wheel (setup.py's build step copies the
    checkout's dbc/amt.dbc there), else the checkout's own dbc/amt.dbc (an editable install, a source tree)."""
    package = Path(__file__).resolve().parents[1]
    shipped = package / "dbc" / "amt.dbc"
    return shipped if shipped.is_file() else package.parent / "dbc" / "amt.dbc"


DEFAULT_DBC: Path = _contract_file()

E2E_HEADER = {"MessageChecksum": (0, 8), "MessageCounter": (8, 4)}  #: E2E P11 CRC at 0|8, counter at 8|4
CHALLENGE_BITS = 16  #: the SecOCChallenge signal's length (hilbus.bus.secoc)


class DbcError(Exception):
    """The DBC file is unreadable or breaks the contract (message is one line)."""


@dataclass(frozen=True, slots=True)
class E2EConfig:
    """A receiver's E2E state machine for one message (AUTOSAR E2E_SMConfigType, counted in frames; the
    values are the DBC's attributes, their defaults its BA_DEF_DEF_)."""

    window: int  #: E2EWindowSize: the last frames judged in VALID
    max_error_valid: int  #: E2EMaxErrorStateValid: more failed frames in the window -> INVALID
    min_ok_init: int  #: E2EMinOkStateInit: consecutive good frames to VALID at start / after a timeout
    min_ok_invalid: int  #: E2EMinOkStateInvalid: consecutive good frames to leave INVALID


@dataclass(frozen=True, slots=True)
class SecOCConfig:
    """An authenticated message (``SecOCEnabled`` 1): its SecOC data id and MAC length, the MAC signal in
    its last bytes (hilbus.bus.secoc)."""

    data_id: int  #: SecOCDataID (16 bit), first input of the MAC
    mac_bits: int  #: SecOCMacBits: truncated CMAC length, whole bytes
    mac_signal: str


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """What a node needs to know about one DBC message."""

    name: str
    frame_id: int
    length: int  #: exact DLC in bytes
    cycle_time_s: float | None  #: GenMsgCycleTime [s]; None if the message is not cyclic
    send_type: str  #: GenMsgSendType by name ("Cyclic", "OnEvent", ...)
    data_id: int  #: E2E data id (16 bit)
    sender: str
    receivers: frozenset[str]
    signals: tuple[str, ...]  #: application signals (counter and CRC excluded)
    e2e: E2EConfig  #: the receiver's E2E state machine
    initial: Mapping[str, float] = field(hash=False)  #: GenSigStartValue, physical, per application signal
    minimum: Mapping[str, float] = field(hash=False)  #: physical [min] per application signal
    maximum: Mapping[str, float] = field(hash=False)  #: physical [max] per application signal
    max_delta_counter: int = 2  #: E2EMaxDeltaCounter
    timeout_s: float | None = None  #: GenMsgTimeoutTime [s]: receive deadline; None = no deadline
    timeout_action: str = "hold"  #: RxTimeoutAction past the deadline: "hold" (last valid value) or "replace"
    counter_signal: str = ""
    crc_signal: str = ""
    is_extended_id: bool = False
    secoc: SecOCConfig | None = None  #: None: not authenticated (a plain-CAN DBC)
    challenge_signal: str = ""  #: SigType SecOCChallenge: the SecOC challenge this node issues in the message


AttrValue = int | float | str | None


def _attr(obj: Message | Signal, db: Database, name: str) -> AttrValue:
    """Attribute value of a message/signal, enum values by name, falling back to BA_DEF_DEF_."""
    attrs = obj.dbc.attributes if obj.dbc is not None else {}
    value: AttrValue
    if name in attrs:
        attribute = attrs[name]
        value, choices = attribute.value, attribute.definition.choices
    else:
        definition = db.dbc.attribute_definitions.get(name) if db.dbc is not None else None
        if definition is None:
            return None
        value, choices = definition.default_value, definition.choices
    if choices and isinstance(value, int) and 0 <= value < len(choices):
        return choices[value]
    return value


def _int_attr(msg: Message, db: Database, name: str, where: str) -> int:
    """An integer attribute of ``msg`` (its own value or the BA_DEF_DEF_ default)."""
    value = _attr(msg, db, name)
    if not isinstance(value, int):
        raise DbcError(f"{where} has {name} {value!r}; declare it as an integer attribute")
    return value


def load_dbc(path: Path | str = DEFAULT_DBC) -> Database:
    """Load ``path`` with cantools in strict mode; DbcError with a one-line reason otherwise."""
    path = Path(path)
    try:
        db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except FileNotFoundError:
        raise DbcError(f"DBC file {path} not found: pass an existing file (the contract is {DEFAULT_DBC})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DbcError(f"cannot read DBC file {path}: {exc}; check the path and permissions") from None
    except Exception as exc:  # cantools raises several parser/strict-mode exception types
        reason = " ".join(str(exc).split())
        raise DbcError(f"invalid DBC file {path}: {reason}; fix it or use {DEFAULT_DBC}") from None
    if not isinstance(db, Database):  # load_file's other result, a diagnostics database, is not a DBC's
        raise DbcError(f"invalid DBC file {path}: not a CAN database; fix it or use {DEFAULT_DBC}")
    return db


@dataclass
class _Signals:
    """A message's signals sorted by role: the E2E header and the application signals with their ranges."""

    counter: str = ""
    crc: str = ""
    mac: Signal | None = None
    challenge: str = ""
    app: list[str] = field(default_factory=list)
    initial: dict[str, float] = field(default_factory=dict)
    minimum: dict[str, float] = field(default_factory=dict)
    maximum: dict[str, float] = field(default_factory=dict)


def _header_signal(found: _Signals, role: str, sig: Signal, where: str) -> None:
    """Take the E2E counter or CRC signal, which must sit where E2E P11 puts it, once."""
    start, length = E2E_HEADER[role]
    is_counter = role == "MessageCounter"
    if (sig.start, sig.length) != (start, length) or (found.counter if is_counter else found.crc):
        raise DbcError(
            f"{where}: one {'counter' if is_counter else 'CRC'}, at {start}|{length} (E2E P11 header), "
            f"expected; got {sig.name}"
        )
    if is_counter:
        found.counter = sig.name
    else:
        found.crc = sig.name


def _physical(sig: Signal, raw: float, where: str) -> float:
    """The physical value of ``raw`` (a number: choices are not decoded)."""
    value = sig.conversion.raw_to_scaled(raw, False)
    if not isinstance(value, (int, float)):
        raise DbcError(f"{where}: signal {sig.name} scales to {value!r}; declare a numeric factor and offset")
    return value


def _app_signal(found: _Signals, sig: Signal, where: str) -> None:
    """Take an application signal with its physical [min|max] (checked to fit its bits) and start value."""
    bits = sig.length
    raw_lo, raw_hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if sig.is_signed else (0, (1 << bits) - 1)
    lo = sig.minimum if sig.minimum is not None else _physical(sig, raw_lo, where)
    hi = sig.maximum if sig.maximum is not None else _physical(sig, raw_hi, where)
    if not raw_lo <= round((lo - sig.offset) / sig.scale) <= round((hi - sig.offset) / sig.scale) <= raw_hi:
        raise DbcError(f"{where}: signal {sig.name} [{lo}|{hi}] does not fit its {bits} bits")
    found.app.append(sig.name)
    found.minimum[sig.name], found.maximum[sig.name] = float(lo), float(hi)
    if sig.raw_initial is not None:
        found.initial[sig.name] = _physical(sig, sig.raw_initial, where)
    else:
        found.initial[sig.name] = min(max(0.0, found.minimum[sig.name]), found.maximum[sig.name])


def _signals(db: Database, msg: Message, where: str) -> _Signals:
    """The message's signals by role (``SigType``); each must be a plain Intel integer signal."""
    found = _Signals()
    for sig in msg.signals:
        if sig.byte_order != "little_endian" or sig.is_float or sig.is_multiplexer or sig.multiplexer_ids:
            raise DbcError(f"{where}: signal {sig.name} must be a plain Intel (little-endian) integer signal")
        role = _attr(sig, db, "SigType")
        if role in E2E_HEADER:
            _header_signal(found, str(role), sig, where)
        elif role == "SecOCMac" and found.mac is None:
            found.mac = sig
        elif role == "SecOCChallenge" and not found.challenge and sig.length == CHALLENGE_BITS:
            found.challenge = sig.name
        elif role in ("SecOCMac", "SecOCChallenge"):
            raise DbcError(f"{where}: one {role} signal{' of 16 bits' if role == 'SecOCChallenge' else ''} expected")
        else:
            _app_signal(found, sig, where)
    if not found.counter or not found.crc:
        raise DbcError(f'{where} needs one SigType "MessageCounter" and one "MessageChecksum" signal')
    return found


def _deadline(db: Database, msg: Message, where: str) -> tuple[float | None, str]:
    """GenMsgTimeoutTime [s] (None: no deadline) and RxTimeoutAction ("hold" or "replace")."""
    timeout_ms = _attr(msg, db, "GenMsgTimeoutTime")
    action = str(_attr(msg, db, "RxTimeoutAction") or "Hold").lower()
    if action not in ("hold", "replace"):
        raise DbcError(f'{where} has RxTimeoutAction {action!r}; use "Hold" or "Replace"')
    if timeout_ms is not None and not isinstance(timeout_ms, int):
        raise DbcError(f"{where} has GenMsgTimeoutTime {timeout_ms!r}; declare it in whole milliseconds")
    timeout_s = timeout_ms / 1000.0 if timeout_ms else None
    cycle_ms = msg.cycle_time
    if timeout_s is not None and cycle_ms and timeout_s < cycle_ms / 1000.0:
        raise DbcError(
            f"{where}: GenMsgTimeoutTime {timeout_ms} ms is shorter than its cycle time {cycle_ms} ms; "
            f"declare at least one cycle (typically 3)"
        )
    return timeout_s, action


def _e2e_config(db: Database, msg: Message, where: str) -> E2EConfig:
    """The E2E state machine attributes of ``msg`` (each its own value or the BA_DEF_DEF_ default)."""
    names = ("E2EWindowSize", "E2EMaxErrorStateValid", "E2EMinOkStateInit", "E2EMinOkStateInvalid")
    window, max_error, min_init, min_invalid = (_int_attr(msg, db, n, where) for n in names)
    if not (window >= 1 and 0 <= max_error < window and min_init >= 1 and min_invalid >= 1):
        raise DbcError(
            f"{where}: E2E state machine window {window}, max errors {max_error}, min OK {min_init}/{min_invalid}; "
            f"declare a window >= 1, fewer errors than the window and at least one good frame to validate"
        )
    return E2EConfig(window, max_error, min_init, min_invalid)


def _secoc(db: Database, msg: Message, found: _Signals, where: str) -> SecOCConfig | None:
    """The SecOC attributes of ``msg``: None unless ``SecOCEnabled`` is 1 (a DBC without them is plain CAN);
    then a ``SigType SecOCMac`` signal of ``SecOCMacBits`` (whole bytes) must fill the frame's last bytes."""
    enabled = _attr(msg, db, "SecOCEnabled")
    if not enabled:
        if found.mac is not None:
            raise DbcError(
                f"{where} has a SecOCMac signal {found.mac.name} but SecOCEnabled is not 1; set it or drop it"
            )
        return None
    bits = _int_attr(msg, db, "SecOCMacBits", where)
    mac = found.mac
    if mac is None or bits % 8 or not 8 <= bits <= 64 or (mac.start, mac.length) != (msg.length * 8 - bits, bits):
        raise DbcError(
            f"{where} enables SecOC with SecOCMacBits {bits!r}; declare one SigType SecOCMac signal of that many "
            f"bits (8..64, whole bytes) in the frame's last bytes, at {msg.length * 8 - bits}|{bits}"
        )
    return SecOCConfig(_int_attr(msg, db, "SecOCDataID", where), bits, mac.name)


def message_spec(db: Database, msg: Message, path: Path) -> MessageSpec:
    """Validate one message against the contract (E2E P11 header, Intel integer signals) and describe it."""
    where = f"DBC {path}: message {msg.name}"
    profile = _attr(msg, db, "E2EProfile")
    if profile != "P11":
        raise DbcError(f'{where} has E2EProfile {profile!r}; every message must declare "P11"')
    send_type = msg.send_type
    if send_type is None or msg.dbc is None or "GenMsgCycleTime" not in msg.dbc.attributes:
        raise DbcError(f"{where} lacks GenMsgCycleTime/GenMsgSendType attributes; declare both")
    found = _signals(db, msg, where)
    timeout_s, action = _deadline(db, msg, where)
    cycle_ms = msg.cycle_time
    return MessageSpec(
        name=msg.name,
        frame_id=msg.frame_id,
        length=msg.length,
        cycle_time_s=cycle_ms / 1000.0 if cycle_ms else None,
        send_type=str(send_type),
        data_id=_int_attr(msg, db, "E2EDataID", where),
        sender=msg.senders[0] if msg.senders else "",
        receivers=frozenset(msg.receivers),
        signals=tuple(found.app),
        initial=found.initial,
        minimum=found.minimum,
        maximum=found.maximum,
        max_delta_counter=_int_attr(msg, db, "E2EMaxDeltaCounter", where),
        counter_signal=found.counter,
        crc_signal=found.crc,
        is_extended_id=msg.is_extended_frame,
        timeout_s=timeout_s,
        timeout_action=action,
        e2e=_e2e_config(db, msg, where),
        secoc=_secoc(db, msg, found, where),
        challenge_signal=found.challenge,
    )


def declared_bitrate(db: Database) -> int | None:
    """The bus's ``Baudrate`` [bit/s] as the DBC declares it (or its BA_DEF_DEF_ default), None if neither."""
    if db.dbc is None:
        return None
    attribute = db.dbc.attributes.get("Baudrate")
    value: AttrValue
    if attribute is not None:
        value = attribute.value
    else:
        definition = db.dbc.attribute_definitions.get("Baudrate")
        value = definition.default_value if definition is not None else None
    return value if isinstance(value, int) else None


def _signal_problem(sig: Signal, unit: str, lo: float, hi: float, resolution: float) -> str | None:
    """What makes ``sig`` unfit for a need (unit, [min|max] not covering [lo, hi], factor too coarse), or None."""
    got_lo = sig.minimum if sig.minimum is not None else -float("inf")
    got_hi = sig.maximum if sig.maximum is not None else float("inf")
    if (sig.unit or "") != unit:
        return f"has unit {sig.unit or ''!r}, the code converts from {unit!r}"
    if got_lo > lo or got_hi < hi:
        return f"has range [{got_lo:g}|{got_hi:g}], the code needs at least [{lo:g}|{hi:g}]"
    if abs(sig.scale) > resolution:
        return f"has factor {sig.scale:g}, the code needs {resolution:g} or finer"
    return None


_ROLE = {"PLANT": "plant", "ECU": "ECU"}


def _check_message(db: Database, name: str, spec: MessageSpec, path: Path | str) -> None:
    """One contract message: sent by its contract sender to the other node, its needed signals present
    and fit (unit, range, resolution)."""
    where = f"DBC {path}: message {name}"
    sender = SENDERS[name]
    if spec.sender != sender or not (spec.receivers - {sender}):
        raise DbcError(
            f"{where} is sent by {spec.sender or 'nobody'} to {', '.join(sorted(spec.receivers)) or 'nobody'}; "
            f"the contract has {sender} send it to the other node; fix it or use {DEFAULT_DBC}"
        )
    msg = db.get_message_by_name(name)
    for sig_name, need in SIGNAL_NEEDS.get(name, {}).items():
        if sig_name not in spec.signals:
            raise DbcError(
                f"{where} lacks signal {sig_name} [{need.unit or '-'}], which the {_ROLE[sender]} sends and the "
                f"{_ROLE['ECU' if sender == 'PLANT' else 'PLANT']} reads; add it or use {DEFAULT_DBC}"
            )
        problem = _signal_problem(msg.get_signal_by_name(sig_name), need.unit, need.lo, need.hi, need.resolution)
        if problem is not None:
            raise DbcError(f"{where}: signal {sig_name} {problem}; fix it or use {DEFAULT_DBC}")


def check_contract(db: Database, specs: Mapping[str, MessageSpec], path: Path | str) -> None:
    """Refuse a DBC that breaks what the code relies on: a message the code names (``hilbus.contract``)
    missing or sent by the wrong node, a needed signal missing or unfit, a frame longer than classic CAN's
    8 bytes, two messages on one id, or two with one E2E data id. One line each, naming the file and the part."""
    ids: dict[tuple[int, bool], str] = {}
    data_ids: dict[int, str] = {}
    for spec in specs.values():
        where = f"DBC {path}: message {spec.name}"
        if spec.length > 8:
            raise DbcError(f"{where} is {spec.length} bytes long; classic CAN frames carry at most 8")
        other = ids.setdefault((spec.frame_id, spec.is_extended_id), spec.name)
        if other != spec.name:
            raise DbcError(f"{where} has id {spec.frame_id:#x}, which {other} has too; give each message its own id")
        other = data_ids.setdefault(spec.data_id, spec.name)
        if other != spec.name:
            raise DbcError(f"{where} has E2EDataID {spec.data_id}, as {other}; give each message its own data id")
    _check_secoc(specs, path)
    for name in CONTRACT_MESSAGES:
        needed = specs.get(name)
        if needed is None:
            raise DbcError(
                f"DBC {path} has no message {name}, which hilbus.contract.messages names; add it or use {DEFAULT_DBC}"
            )
        _check_message(db, name, needed, path)


def _check_secoc(specs: Mapping[str, MessageSpec], path: Path | str) -> None:
    """Authenticated messages only where the code verifies them (``hilbus.contract.needs.SECOC_MESSAGES``),
    each with its own SecOC data id, and then the receiver's challenge in ``CHALLENGE_MESSAGE``."""
    secured = {n: s.secoc for n, s in specs.items() if s.secoc is not None}
    data_ids: dict[int, str] = {}
    for name, config in secured.items():
        if name not in SECOC_MESSAGES:
            raise DbcError(
                f"DBC {path}: message {name} enables SecOC; only {', '.join(sorted(SECOC_MESSAGES))} are "
                f"authenticated by the code: set its SecOCEnabled to 0"
            )
        other = data_ids.setdefault(config.data_id, name)
        if other != name:
            raise DbcError(
                f"DBC {path}: message {name} has SecOCDataID {config.data_id}, as {other}; give each its own"
            )
    challenge = specs.get(CHALLENGE_MESSAGE)
    if secured and (challenge is None or not challenge.challenge_signal):
        raise DbcError(
            f"DBC {path} enables SecOC on {', '.join(sorted(secured))} but {CHALLENGE_MESSAGE} has no 16-bit "
            f"SigType SecOCChallenge signal, which the freshness needs; add it or use {DEFAULT_DBC}"
        )


def contract_id(db: Database, specs: Mapping[str, MessageSpec]) -> int:
    """32-bit id of what two nodes must agree on: per message its id, length, sender, receivers, period,
    deadline, E2E attributes and state machine, and per signal its layout, scaling, range, unit and role.
    Comments, value tables and the order of the file do not count. First 32 bits of a SHA-256."""
    parts = []
    for spec in sorted(specs.values(), key=lambda s: (s.frame_id, s.is_extended_id)):
        parts.append(
            repr(
                (
                    spec.name,
                    spec.frame_id,
                    spec.is_extended_id,
                    spec.length,
                    spec.sender,
                    sorted(spec.receivers),
                    spec.cycle_time_s,
                    spec.send_type,
                    spec.data_id,
                    spec.max_delta_counter,
                    spec.timeout_s,
                    spec.timeout_action,
                    spec.e2e,
                    spec.secoc,
                    spec.challenge_signal,
                )
            )
        )
        for sig in sorted(db.get_message_by_name(spec.name).signals, key=lambda s: s.start):
            parts.append(
                repr(
                    (
                        sig.name,
                        sig.start,
                        sig.length,
                        sig.byte_order,
                        sig.is_signed,
                        sig.scale,
                        sig.offset,
                        sig.minimum,
                        sig.maximum,
                        sig.unit or "",
                        _attr(sig, db, "SigType"),
                        sig.raw_initial,
                    )
                )
            )
    return int.from_bytes(hashlib.sha256("\n".join(parts).encode()).digest()[:4], "big")
