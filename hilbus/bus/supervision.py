"""Receive supervision for one node: deadlines per message, latest valid values, counts per reason.

Deadline monitoring in the AUTOSAR COM manner: a message that has never arrived is in *first timeout*
once ``first_timeout_s`` (default: its timeout) has passed since ``start``; one that stopped arriving is
in *timeout* once ``timeout_s`` (default 3 × GenMsgCycleTime) has passed since its last valid frame.
Non-cyclic messages (the lockstep ones) have no deadline unless one is given. Latest values start at
the DBC start values (GenSigStartValue) and are replaced only by frames that passed every check.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum

from hilbus.bus.codec import REJECT_REASONS, Codec, Decoded, Rejected

DEFAULT_TIMEOUT_CYCLES = 3.0


class RxState(Enum):
    WAITING = "waiting"              #: no frame yet, first deadline not reached
    FIRST_TIMEOUT = "first_timeout"  #: no frame ever, first deadline passed
    OK = "ok"
    TIMEOUT = "timeout"              #: frames arrived, then stopped for longer than the timeout


@dataclass
class RxCounts:
    """Per-message counters."""

    received: int = 0                 #: accepted frames
    lost: int = 0                     #: frames missing according to the counter
    jumps: int = 0                    #: accepted frames whose counter jumped by more than MaxDeltaCounter
    timeouts: int = 0                 #: transitions into TIMEOUT or FIRST_TIMEOUT
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))


class RxSupervisor:
    """Tracks every RX message of ``codec``'s node; times are monotonic seconds given by the caller."""

    def __init__(self, codec: Codec, start: float, *, timeout_cycles: float = DEFAULT_TIMEOUT_CYCLES,
                 timeouts_s: Mapping[str, float | None] | None = None,
                 first_timeout_s: Mapping[str, float | None] | float | None = None) -> None:
        self.codec = codec
        self.start = start
        self.timeout_s: dict[str, float | None] = {}
        self.first_timeout_s: dict[str, float | None] = {}
        for name, spec in codec.rx.items():
            default = None if spec.cycle_time_s is None else timeout_cycles * spec.cycle_time_s
            self.timeout_s[name] = (timeouts_s or {}).get(name, default)
            if isinstance(first_timeout_s, Mapping):
                self.first_timeout_s[name] = first_timeout_s.get(name, self.timeout_s[name])
            else:
                self.first_timeout_s[name] = self.timeout_s[name] if first_timeout_s is None else first_timeout_s
        self.latest: dict[str, dict[str, float]] = {n: dict(s.initial) for n, s in codec.rx.items()}
        self.last_rx: dict[str, float | None] = dict.fromkeys(codec.rx)
        self.counts: dict[str, RxCounts] = {n: RxCounts() for n in codec.rx}
        self.unknown: dict[int, int] = {}   #: frame id -> count of frames whose id is not in the DBC
        self.other: dict[str, dict[str, int]] = {}  #: DBC messages this node does not receive -> reason counts
        self._timed_out: set[str] = set()

    def on_frame(self, result: Decoded | Rejected, now: float) -> Decoded | None:
        """Account for one decoded or rejected frame; returns the Decoded if its values were taken."""
        if isinstance(result, Decoded):
            counts = self.counts.get(result.name)
            if counts is None:
                return None
            counts.received += 1
            counts.lost += result.lost
            counts.jumps += result.jump
            self.latest[result.name] = result.signals
            self.last_rx[result.name] = now
            self._timed_out.discard(result.name)
            return result
        name = result.name
        if name is None:
            self.unknown[result.frame_id] = self.unknown.get(result.frame_id, 0) + 1
        elif name in self.counts:
            self.counts[name].rejected[result.reason] += 1
        else:
            per = self.other.setdefault(name, {})
            per[result.reason] = per.get(result.reason, 0) + 1
        return None

    def state(self, name: str, now: float) -> RxState:
        """Deadline state of RX message ``name`` at ``now``."""
        last = self.last_rx[name]
        if last is None:
            limit = self.first_timeout_s[name]
            return RxState.FIRST_TIMEOUT if limit is not None and now - self.start > limit else RxState.WAITING
        limit = self.timeout_s[name]
        return RxState.TIMEOUT if limit is not None and now - last > limit else RxState.OK

    def timed_out(self, now: float) -> list[str]:
        """RX messages past their deadline (first timeout or timeout) at ``now``; counts new timeouts and
        resynchronises their counter check so the first frame after the gap is accepted."""
        out = []
        for name in self.counts:
            if self.state(name, now) in (RxState.FIRST_TIMEOUT, RxState.TIMEOUT):
                out.append(name)
                if name not in self._timed_out:
                    self._timed_out.add(name)
                    self.counts[name].timeouts += 1
                    self.codec.resync(name)
        return out

    def first_timeouts(self, now: float) -> list[str]:
        """RX messages never received whose first deadline has passed (e.g. the peer is not running)."""
        return [n for n in self.counts if self.state(n, now) is RxState.FIRST_TIMEOUT]

    def never_received(self) -> list[str]:
        return [n for n, t in self.last_rx.items() if t is None]

    def all_received(self, names: Iterable[str] | None = None) -> bool:
        """True once every (given) RX message has delivered at least one valid frame."""
        return all(self.last_rx[n] is not None for n in (self.codec.rx if names is None else names))

    def total_rejected(self) -> int:
        return (sum(sum(c.rejected.values()) for c in self.counts.values()) + sum(self.unknown.values())
                + sum(sum(v.values()) for v in self.other.values()))
