"""Receive supervision for one node: deadlines per message, latest valid values with their age, counts.

Deadline monitoring in the manner of AUTOSAR COM. Each RX message has the receive deadline the DBC
declares (``GenMsgTimeoutTime``; non-cyclic messages such as the lockstep markers have none):

* a message that has never arrived is WAITING, and in FIRST_TIMEOUT once its first deadline has passed
  since ``start`` (by default the same deadline);
* one that arrived is OK while its last valid frame is younger than the deadline, then TIMEOUT;
* :meth:`values` gives what the application uses: the last valid value (with :meth:`age`), and past the
  deadline the message's ``RxTimeoutAction`` substitute: ``hold`` keeps the last valid value, ``replace``
  gives the DBC start values (GenSigStartValue).

Latest values start at the DBC start values and change only with frames that passed every check and that
the message's E2E state machine (``hilbus.bus.e2e``) lets through. A frame whose counter repeats or jumps
is never used, and the message's values go back to its last *confirmed* frame, one that a good frame in
sequence followed (a counter failure means this frame or one before it was not the real sender's, so a
spoof that got through once is never held). After a run of such frames the message is INVALID until
several good frames in a row came (a frame refused meanwhile counts as ``e2e_invalid``). On a receive
timeout the machine starts again from NODATA, unless it is INVALID. Its state changes, frames on this
node's own ids that it did not send (``foreign``, counted by the endpoint) and a peer announcing another
contract id are recorded in :attr:`RxSupervisor.events`, and so is same-bus cross-talk: the peer's contract id
message going INVALID, two senders' alive counters interleaving on it, or valid frames of the node's own
contract id message from another sender, a second node of its kind (``cross_talk``; the run ends).

What the application does with an old value (hold its outputs, enter a safe state after a fault-tolerant
time) is the node's policy, not this module's. Times are seconds on the caller's clock (monotonic in
realtime, simulated in lockstep).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum

from hilbus.bus.codec import REJECT_REASONS, SEQUENCE_FAILURES, Codec, Decoded, Rejected
from hilbus.bus.e2e import E2EMachine, E2EState


class RxState(Enum):
    """Deadline state of one RX message."""

    WAITING = "waiting"  #: no frame yet, first deadline not reached
    FIRST_TIMEOUT = "first_timeout"  #: no frame ever, first deadline passed
    OK = "ok"
    TIMEOUT = "timeout"  #: frames arrived, then stopped for longer than the deadline


_LATE = (RxState.FIRST_TIMEOUT, RxState.TIMEOUT)
TWIN_FRAMES = 1  #: frames showing a second node of this node's kind and DBC (Endpoint.counts.twins): cross-talk
FOREIGN_QUIET_S = 1.0  #: a foreign frame after this long without one starts a new E2E_FOREIGN event [s]
EPS_S = 1e-9  #: ages are whole cycles in lockstep (float differences of k * dt): reaching a deadline is not passing it


@dataclass
class RxCounts:
    """Per-message counters."""

    received: int = 0  #: accepted frames
    lost: int = 0  #: frames missing according to the counter (not counted across a timeout)
    timeouts: int = 0  #: transitions into TIMEOUT or FIRST_TIMEOUT
    invalid: int = 0  #: transitions of the E2E state machine into INVALID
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
        self.e2e: dict[str, E2EMachine] = {n: E2EMachine(s.e2e) for n, s in codec.rx.items()}
        #: per RX message: its sender's cycles up to the latest used frame, counted from the alive counter
        #: (each used frame 1 + the frames it shows lost; a first frame after a timeout counts 1): the sender's
        #: time base, which a sender that pauses does not advance (``InputAges.plant_cycle``)
        self.sequence: dict[str, int] = dict.fromkeys(codec.rx, 0)
        #: per RX message: the last used frame not yet followed by a good one, and the last that was (its
        #: values, time and sequence): a counter failure takes the message back to the confirmed one
        self._pending: dict[str, tuple[dict[str, float], float, int]] = {}
        self._confirmed: dict[str, tuple[dict[str, float], float, int]] = {}
        #: frames on this node's own TX ids that it did not send, per message (the endpoint counts them), and
        #: the frames that show a second node of this kind (``Endpoint.counts.twins``: cross-talk)
        self.foreign: Counter[str] = Counter()
        self.twins: Counter[str] = Counter()
        self._foreign_seen: Counter[str] = Counter()
        self._foreign_last: dict[str, float] = {}
        #: (time, kind, detail): E2E_INVALID, E2E_VALID, E2E_FOREIGN, CONTRACT_MISMATCH, CROSS_TALK, in time order
        self.events: list[tuple[float, str, str]] = []
        #: one line when the peer announced another contract id than this node's DBC (the run must end)
        self.contract_mismatch: str | None = None
        self._contract_seen: int | None = None  #: the id of the last peer contract id frame checked
        #: one line when two senders of the peer's contract id message were seen (the run must end)
        self.cross_talk: str | None = None

    def _judge(self, name: str, good: bool, now: float) -> bool:
        """Feed one frame's E2E result to ``name``'s state machine; True if its values may be used."""
        machine = self.e2e[name]
        before = machine.state
        use = machine.feed(good)
        after = machine.state
        if after is not before and (after is E2EState.INVALID or before is E2EState.INVALID):
            if after is E2EState.INVALID:
                self.counts[name].invalid += 1
                self._check_cross_talk(name, now)
            kind = "E2E_INVALID" if after is E2EState.INVALID else "E2E_VALID"
            bad = {r: n for r, n in self.counts[name].rejected.items() if n and r in SEQUENCE_FAILURES}
            detail = f"{name}: {before.value} -> {after.value} (rejected so far: {bad or 'none'})"
            self.events.append((now, kind, detail))
        return use

    def _check_cross_talk(self, name: str, now: float) -> None:
        """The peer's contract id message went INVALID: two streams of it interleave (two alive counters on one
        id fail at least every other frame; one peer's lost frame or restart is a single failure, below the
        state machine's limit). That is a second bench on this bus (two realtime pairs on one udp port) or
        the peer started twice: its frames must not be used as data, so the run ends (:attr:`refusal`)."""
        if self.codec.contract_rx is None or name != self.codec.contract_rx[0] or self.cross_talk is not None:
            return
        self._cross_talk(f"two senders of {name} (their alive counters interleave)", now)

    def _cross_talk(self, what: str, now: float) -> None:
        self.cross_talk = (
            f"cross-talk: {what} on this bus: another bench on the same bus or udp port, or a node started "
            "twice; give each run its own --bus udp:PORT"
        )
        self.events.append((now, "CROSS_TALK", self.cross_talk))

    @property
    def refusal(self) -> str | None:
        """Why the run must end now (a contract mismatch or cross-talk), in one line, or None."""
        return self.contract_mismatch or self.cross_talk

    def check_contract(self, result: Decoded, now: float) -> None:
        """The peer's contract id frame: a mismatch is recorded once (the runtime ends the run on it) when the
        same other id is checked twice in a row: one random frame whose CRC-8 passes by chance (1 in 256) must
        not end a realtime run. (Lockstep checks a frame on arrival and again with its step's group, and
        resends a step's frames unchanged: there a real mismatch is refused at its first frame too.)"""
        if self.codec.contract_rx is None or result.name != self.codec.contract_rx[0]:
            return
        got = round(result.signals[self.codec.contract_rx[1]])
        own = self.codec.contract_id
        seen, self._contract_seen = self._contract_seen, got
        if got == own or seen != got:
            return
        if self.contract_mismatch is None:
            self.contract_mismatch = (
                f"contract mismatch: the peer's DBC has contract id {got:#010x} ({result.name}), this node's "
                f"{self.codec.dbc_path} has {own:#010x}; give both nodes the same --dbc"
            )
            self.events.append((now, "CONTRACT_MISMATCH", self.contract_mismatch))

    def on_frame(self, result: Decoded | Rejected, now: float) -> Decoded | None:
        """Account for one decoded or rejected frame; returns the Decoded if its values were taken."""
        if isinstance(result, Decoded):
            counts = self.counts.get(result.name)
            if counts is None:
                return None
            self.check_contract(result, now)
            after_good = self.e2e[result.name].last_good
            if not self._judge(result.name, True, now):
                self._pending.pop(result.name, None)
                counts.rejected["e2e_invalid"] += 1
                self.rejected_total["e2e_invalid"] += 1
                return None
            counts.received += 1
            last = self.last_rx[result.name]
            pending = self._pending.get(result.name)
            if pending is not None and after_good:
                self._confirmed[result.name] = pending
            seq = self.sequence[result.name] + 1 + (0 if result.name in self._late else result.lost)
            self._pending[result.name] = (result.signals, now, seq)
            if last is not None:
                counts.longest_gap_s = max(counts.longest_gap_s, now - last)
            if result.name not in self._late:  # a counter gap across a timeout is the timeout, not lost frames
                counts.lost += result.lost
            self.latest[result.name] = result.signals
            self.last_rx[result.name] = now
            self.sequence[result.name] = seq
            self._late.discard(result.name)
            return result
        name = result.name
        if name is None:
            self.unknown[result.frame_id] = self.unknown.get(result.frame_id, 0) + 1
        elif name in self.counts:
            self.counts[name].rejected[result.reason] += 1
            self.rejected_total[result.reason] += 1
            if result.reason in SEQUENCE_FAILURES:
                self._judge(name, False, now)
                # this frame or one before it was another sender's: back to the last confirmed frame
                self._pending.pop(name, None)
                confirmed = self._confirmed.get(name)
                if confirmed is not None:
                    self.latest[name], self.last_rx[name], self.sequence[name] = confirmed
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
        it, lets the codec take the next frame as a first frame and restarts the message's E2E state machine
        (a restarted peer's counter starts anew), unless it is INVALID: then it still needs its good frames in
        a row, or a spoof stream that made it INVALID would get in on every timeout its own frames cause.
        Records the first foreign frame of each burst as an event."""
        out = []
        for name in self.counts:
            if self.state(name, now) in _LATE:
                out.append(name)
                if name not in self._late:
                    self._late.add(name)
                    self.counts[name].timeouts += 1
                    self.codec.resync(name)
                    if self.e2e[name].state is not E2EState.INVALID:  # INVALID survives: no way in for a spoof
                        self.e2e[name].reset()
                    self._pending.pop(name, None)  # the next frame is a new start: it confirms nothing before
        self.check_twins(now)
        for name, n in self.foreign.items():
            if n != self._foreign_seen[name]:
                if now - self._foreign_last.get(name, -math.inf) > FOREIGN_QUIET_S:
                    self.events.append((now, "E2E_FOREIGN", f"{name}: a frame on this node's own id it did not send"))
                self._foreign_seen[name] = n
                self._foreign_last[name] = now
        return out

    def check_twins(self, now: float) -> None:
        """Cross-talk once the endpoint saw another node of this kind (``twins``). Part of :meth:`update`, and
        called by lockstep while it waits too: there a second bench's frames stall the steps, so no update."""
        for name, n in self.twins.items():
            if n >= TWIN_FRAMES and self.cross_talk is None:
                self._cross_talk(f"another sender of this node's own {name} (a second node of its kind, same DBC)", now)

    def second_sender(self, what: str, now: float) -> None:
        """Lockstep: another sender is on the bus (``what`` says how it showed: two different frames of one
        message in steps in a row, or valid frames on this node's own ids). Its frames cannot be told from
        the peer's, which sends one frame per message and step and resends the same bytes: the run ends."""
        if self.cross_talk is None:
            self.cross_talk = (
                f"second sender: {what}: an intruder, another bench on the same bus or udp port, or a node "
                "started twice; lockstep cannot tell the peer's frames from its, so the run ends (give each run "
                "its own --bus udp:PORT)"
            )
            self.events.append((now, "CROSS_TALK", self.cross_talk))

    def e2e_invalid(self, names: Iterable[str]) -> bool:
        """True if any of ``names`` is INVALID or INIT in its E2E state machine (its values are not used)."""
        return any(self.e2e[n].state in (E2EState.INVALID, E2EState.INIT) for n in names)

    def e2e_lines(self) -> list[str]:
        """E2E faults for the exit summary: the messages that went INVALID (the endpoint reports foreign
        frames, a contract mismatch is the run's end reason)."""
        lines = []
        for name, c in self.counts.items():
            if c.invalid or self.e2e[name].state is E2EState.INVALID:
                refused = c.rejected["e2e_invalid"]
                lines.append(
                    f"E2E fault: {name} INVALID {c.invalid}× ({refused} passed frames not used while INVALID), "
                    f"now {self.e2e[name].state.value}"
                )
        return lines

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
