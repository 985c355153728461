"""Bus load computed from the DBC (vcan and udp have no bit timing, so it cannot be observed there).

Frame lengths for classic CAN including the 3-bit interframe space: nominal (no stuffing)
``47 + 8·s`` bits for an 11-bit id (``67 + 8·s`` for 29-bit), and worst case with bit stuffing
``g + 8·s + 13 + floor((g + 8·s − 1) / 4)`` with ``g = 34`` (11-bit) or ``54`` (29-bit), s = data bytes
(Davis, Burns, Bril, Lukkien 2007): 111 and 135 bits for an 8-byte frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hilbus.bus.dbc import DEFAULT_DBC, DbcError, declared_bitrate, load_dbc, message_spec
from hilbus.contract.messages import BASE_PERIOD_S

LOAD_LIMIT = 0.50  #: worst-case cyclic load allowed (safety-critical powertrain convention)


def frame_bits_nominal(dlc: int, extended: bool = False) -> int:
    """Bits on the wire for a data frame without stuffing, interframe space included."""
    return (67 if extended else 47) + 8 * dlc


def frame_bits_worst(dlc: int, extended: bool = False) -> int:
    """Bits on the wire for a data frame with worst-case bit stuffing, interframe space included."""
    g = 54 if extended else 34
    return g + 8 * dlc + 13 + (g + 8 * dlc - 1) // 4


@dataclass(frozen=True)
class MessageLoad:
    """One message's frame length in bits and its share of the bitrate."""

    name: str
    frame_id: int
    sender: str
    dlc: int
    cycle_s: float | None  #: None for the non-cyclic (lockstep) messages
    send_type: str
    nominal_bits: int
    worst_bits: int
    nominal_load: float  #: fraction of the bitrate (cyclic) or per step at the base cycle (lockstep)
    worst_load: float


@dataclass(frozen=True)
class BusLoad:
    """Every message's load at ``bitrate``, cyclic ones apart from the lockstep markers."""

    bitrate: int
    base_cycle_s: float
    cyclic: tuple[MessageLoad, ...]
    event: tuple[MessageLoad, ...]  #: lockstep messages, loads as if one step ran per base cycle

    @property
    def cyclic_nominal(self) -> float:
        """Cyclic load without stuffing (fraction of the bitrate)."""
        return sum(m.nominal_load for m in self.cyclic)

    @property
    def cyclic_worst(self) -> float:
        """Cyclic load at worst-case stuffing, each frame at its own length."""
        return sum(m.worst_load for m in self.cyclic)

    @property
    def cyclic_all_135(self) -> float:
        """Pessimistic bound: every cyclic frame counted as an 8-byte worst-case frame (135 bits)."""
        return sum(frame_bits_worst(8) / m.cycle_s / self.bitrate for m in self.cyclic if m.cycle_s)

    @property
    def event_worst(self) -> float:
        """The lockstep markers' worst-case load at one step per base cycle."""
        return sum(m.worst_load for m in self.event)


def bus_load(dbc: Path | str = DEFAULT_DBC, bitrate: int | None = None) -> BusLoad:
    """Per-message and total load of ``dbc`` at its declared ``Baudrate`` (or ``bitrate``)."""
    db = load_dbc(dbc)
    if bitrate is None:
        bitrate = declared_bitrate(db)
        if bitrate is None:
            raise DbcError(f'DBC {dbc} declares no Baudrate; add BA_ "Baudrate" or give the bitrate')
    specs = {m.name: message_spec(db, m, Path(dbc)) for m in db.messages}
    cycles = [s.cycle_time_s for s in specs.values() if s.cycle_time_s]
    base = min(cycles) if cycles else BASE_PERIOD_S
    cyclic: list[MessageLoad] = []
    event: list[MessageLoad] = []
    for s in sorted(specs.values(), key=lambda s: s.frame_id):
        nb, wb = frame_bits_nominal(s.length, s.is_extended_id), frame_bits_worst(s.length, s.is_extended_id)
        period = s.cycle_time_s or base
        row = MessageLoad(
            s.name,
            s.frame_id,
            s.sender,
            s.length,
            s.cycle_time_s,
            s.send_type,
            nb,
            wb,
            nb / period / bitrate,
            wb / period / bitrate,
        )
        (cyclic if s.cycle_time_s else event).append(row)
    return BusLoad(bitrate, base, tuple(cyclic), tuple(event))


def format_bus_load(load: BusLoad, limit: float = LOAD_LIMIT) -> str:
    """The table tools/busload.py prints."""
    head = (
        f"{'message':<22} {'id':>6} {'from':<5} {'dlc':>3} {'cycle':>8} {'bits':>4} {'worst':>5} "
        f"{'nominal':>8} {'worst':>8}"
    )
    out = [
        f"bus load at {load.bitrate / 1e6:g} Mbit/s (frame bits incl. 3-bit IFS; worst = max. bit stuffing)",
        head,
        "-" * len(head),
    ]
    for m in load.cyclic:
        cycle_ms = m.cycle_s * 1e3 if m.cycle_s else 0.0  # every cyclic message has one
        out.append(
            f"{m.name:<22} {m.frame_id:>#6x} {m.sender:<5} {m.dlc:>3} {cycle_ms:>6g}ms "
            f"{m.nominal_bits:>4} {m.worst_bits:>5} {m.nominal_load:>8.2%} {m.worst_load:>8.2%}"
        )
    out.append(
        f"{'cyclic total':<22} {'':>6} {'':<5} {'':>3} {'':>8} {'':>4} {'':>5} "
        f"{load.cyclic_nominal:>8.2%} {load.cyclic_worst:>8.2%}"
    )
    verdict = "OK" if load.cyclic_all_135 <= limit else "OVER LIMIT"
    out.append(
        f"worst-case cyclic load, every frame counted as a 135-bit stuffed 8-byte frame: "
        f"{load.cyclic_all_135:.2%} (limit {limit:.0%}): {verdict}"
    )
    out.append(f"(worst case at each frame's own length: {load.cyclic_worst:.2%}; nominal: {load.cyclic_nominal:.2%})")
    out.append("")
    out.append(
        f"lockstep-only messages (sent once per step; load if one step ran per "
        f"{load.base_cycle_s * 1e3:g} ms of wall time):"
    )
    for m in load.event:
        out.append(
            f"{m.name:<22} {m.frame_id:>#6x} {m.sender:<5} {m.dlc:>3} {m.send_type:>8} "
            f"{m.nominal_bits:>4} {m.worst_bits:>5} {m.nominal_load:>8.2%} {m.worst_load:>8.2%}"
        )
    out.append(
        f"(lockstep runs as fast as the machine allows, so this is no bit-timed load; on a real bus at one "
        f"step per {load.base_cycle_s * 1e3:g} ms the markers would add {load.event_worst:.2%} worst case)"
    )
    return "\n".join(out)
