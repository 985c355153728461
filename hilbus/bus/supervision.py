"""Receive supervision for one node: deadlines per message, latest valid values with their age, counts.

Deadline monitoring in the manner of AUTOSAR COM. Each RX message has the receive deadline the DBC
declares (``GenMsgTimeoutTime``; non-cyclic messages such as the lockstep markers have none):

* a message that has never arrived is WAITING, and in FIRST_TIMEOUT once its first deadline has passed
  since ``start`` (by default the same deadline);
* one that arrived is OK while its last valid frame is younger than the deadline, then TIMEOUT;
* :meth:`values` gives what the application uses: the last valid value (with :meth:`age`), and past the
  deadline the message's ``RxTimeoutAction`` substitute: ``hold`` keeps the last valid value, ``replace``
  gives the DBC start values (GenSigStartValue).

Latest values start at the DBC start values and change only with frames that passed every check. What
the application does with an old value (hold its outputs, enter a safe state after a fault-tolerant
time) is the node's policy, not this module's. Times are seconds on the caller's clock (monotonic in
realtime, simulated in lockstep).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum

from hilbus.bus.codec import REJECT_REASONS, Codec, Decoded, Rejected


class RxState(Enum):
    """Deadline state of one RX message."""

    WAITING = "waiting"  #: no frame yet, first deadline not reached
    FIRST_TIMEOUT = "first_timeout"  #: no frame ever, first deadline passed
    OK = "ok"
    TIMEOUT = "timeout"  #: frames arrived, then stopped for longer than the deadline


_LATE = (RxState.FIRST_TIMEOUT, RxState.TIMEOUT)
EPS_S = 1e-9  #: ages are whole cycles in lockstep (float differences of k * dt): reaching a deadline is not passing it


@dataclass
class RxCounts:
    """Per-message counters."""

    received: int = 0  #: accepted frames
    lost: int = 0  #: frames missing according to the counter (not counted across a timeout)
    jumps: int = 0  #: accepted frames whose counter jumped by more than MaxDeltaCounter
    timeouts: int = 0  #: transitions into TIMEOUT or FIRST_TIMEOUT
    longest_gap_s: float = 0.0  #: longest time between two accepted frames
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))


class RxSupervisor:
    """Tracks every RX message of ``codec``'s node; times are seconds given by the caller."""

    def __init__(
        self,
        codec: Codec,
        start: float,
        *,
        timeouts_s: Mapping[str, float | None] | None = None,
        first_timeout_s: Mapping[str, float | None] | float | None = None,
    ) -> None:
        self.codec = codec
        self.start = start
        self.timeout_s: dict[str, float | None] = {}
        self.first_timeout_s: dict[str, float | None] = {}
        for name, spec in codec.rx.items():
            self.timeout_s[name] = (timeouts_s or {}).get(name, spec.timeout_s)
            if isinstance(first_timeout_s, Mapping):
                self.first_timeout_s[name] = first_timeout_s.get(name, self.timeout_s[name])
            else:
                self.first_timeout_s[name] = self.timeout_s[name] if first_timeout_s is None else first_timeout_s
        self.initial: dict[str, dict[str, float]] = {n: dict(s.initial) for n, s in codec.rx.items()}
        self.latest: dict[str, dict[str, float]] = {n: dict(v) for n, v in self.initial.items()}
        self.replace = frozenset(n for n, s in codec.rx.items() if s.timeout_action == "replace")
        self.last_rx: dict[str, float | None] = dict.fromkeys(codec.rx)
        self.counts: dict[str, RxCounts] = {n: RxCounts() for n in codec.rx}
        self.rejected_total: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)  #: over every RX message, by reason
        self.unknown: dict[int, int] = {}  #: frame id -> count of frames whose id is not in the DBC
        self.other: dict[str, dict[str, int]] = {}  #: DBC messages this node does not receive -> reason counts
        self._late: set[str] = set()

    def on_frame(self, result: Decoded | Rejected, now: float) -> Decoded | None:
        """Account for one decoded or rejected frame; returns the Decoded if its values were taken."""
        if isinstance(result, Decoded):
            counts = self.counts.get(result.name)
            if counts is None:
                return None
            counts.received += 1
            last = self.last_rx[result.name]
            if last is not None:
                counts.longest_gap_s = max(counts.longest_gap_s, now - last)
            if result.name not in self._late:  # a counter gap across a timeout is the timeout, not lost frames
                counts.lost += result.lost
                counts.jumps += result.jump
            self.latest[result.name] = result.signals
            self.last_rx[result.name] = now
            self._late.discard(result.name)
            return result
        name = result.name
        if name is None:
            self.unknown[result.frame_id] = self.unknown.get(result.frame_id, 0) + 1
        elif name in self.counts:
            self.counts[name].rejected[result.reason] += 1
            self.rejected_total[result.reason] += 1
        else:
            per = self.other.setdefault(name, {})
            per[result.reason] = per.get(result.reason, 0) + 1
        return None

    def state(self, name: str, now: float) -> RxState:
        """Deadline state of RX message ``name`` at ``now``."""
        last = self.last_rx[name]
        if last is None:
            limit = self.first_timeout_s[name]
            return RxState.FIRST_TIMEOUT if limit is not None and now - self.start > limit + EPS_S else RxState.WAITING
        limit = self.timeout_s[name]
        return RxState.TIMEOUT if limit is not None and now - last > limit + EPS_S else RxState.OK

    def age(self, name: str, now: float) -> float:
        """Seconds since the last valid frame of ``name`` (inf if none yet)."""
        last = self.last_rx[name]
        return math.inf if last is None else now - last

    def update(self, now: float) -> list[str]:
        """Once per cycle: the RX messages past their deadline at ``now``. Counts each new timeout and, on
        it, lets the codec take the next frame as a first frame (a restarted peer's counter starts anew)."""
        out = []
        for name in self.counts:
            if self.state(name, now) in _LATE:
                out.append(name)
                if name not in self._late:
                    self._late.add(name)
                    self.counts[name].timeouts += 1
                    self.codec.resync(name)
        return out

    def values(self, name: str, now: float) -> Mapping[str, float]:
        """What the application uses for ``name`` at ``now``: the last valid values, or past the deadline
        the DBC start values when the message's RxTimeoutAction is Replace."""
        if name in self.replace and self.state(name, now) in _LATE:
            return self.initial[name]
        return self.latest[name]

    def view(self, now: float) -> Mapping[str, Mapping[str, float]]:
        """:meth:`values` of every RX message."""
        if not self.replace:
            return self.latest
        return {name: self.values(name, now) for name in self.latest}

    def all_received(self, names: Iterable[str] | None = None) -> bool:
        """True once every (given) RX message has delivered at least one valid frame."""
        return all(self.last_rx[n] is not None for n in (self.codec.rx if names is None else names))

    def last_valid(self, names: Iterable[str] | None = None) -> float | None:
        """Time of the latest valid frame of any of ``names`` (default: every RX message), or None."""
        times = [t for n in (self.codec.rx if names is None else names) if (t := self.last_rx[n]) is not None]
        return max(times) if times else None

    def total_rejected(self) -> int:
        """Frames rejected so far: the RX messages', unknown ids' and other DBC messages'."""
        return (
            sum(sum(c.rejected.values()) for c in self.counts.values())
            + sum(self.unknown.values())
            + sum(sum(v.values()) for v in self.other.values())
        )

    def seen_line(self) -> str:
        """What arrived that was not used, in one line (for a 'waiting for the peer' report), or ''."""
        parts = []
        for name, c in self.counts.items():
            bad = {r: n for r, n in c.rejected.items() if n}
            if bad:
                parts.append(f"{name} rejected " + ", ".join(f"{r}×{n}" for r, n in bad.items()))
        for name, reasons in sorted(self.other.items()):
            parts.append(f"{name} (not received by {self.codec.node}) ×{sum(reasons.values())}")
        if self.unknown:
            ids = ", ".join(f"{fid:#x}×{n}" for fid, n in sorted(self.unknown.items())[:6])
            parts.append(f"ids not in the DBC: {ids}")
        return "; ".join(parts)
