"""Lockstep: the plant is the time master and both nodes compute exactly once per step, on every backend.

Protocol (per step k, base cycle 1 ms of simulated time):

* the master sends its data frames due at k, then ``HIL_Step(k, n)`` with n = how many it sent;
* the follower keeps the master's data frames that arrive between two markers. On ``HIL_Step(k, n)``
  holding exactly n frames of n different messages, it computes once on them, sends its frames due at
  k, then ``HIL_StepAck(k, m)``; holding fewer (a frame was lost) it waits for the resend;
* the master advances when ``HIL_StepAck(k, m)`` comes with exactly m of the follower's frames before it.
  Otherwise, after ``retransmit_s``, it resends step k (the same bytes); a follower that already
  computed step k answers a repeated ``HIL_Step(k)`` by resending its stored answer, never recomputing.

Duplicates and stale answers are recognised by the step index in the markers, never by the E2E alive
counters: those belong to the data and are checked by the codec, on exactly one copy of each frame per
step. So a follower that restarts (its counters start anew) is taken at the next complete step, and the
master never hangs on a counter it has already seen. Markers are checked for CRC, length and range only
(``Codec.decode(sequence=False)``): a retransmission repeats its counter on purpose.

Both nodes' contract id messages travel as data frames; each is also checked on arrival, complete step
or not, so two nodes with different DBCs (an id moved on one side: that side's frames never make a complete
step) end with a one-line refusal on both sides (the refusing node sends its own id once more on the way
out) instead of waiting for each other.

Another sender on the bus (an intruder with a valid CRC, a second bench on the same udp port): the peer
sends one frame per message and step and resends the same bytes, so two different frames of one message
between two markers refuse the group (counted as ``conflicts``; the peer resends), and ``CONFLICT_STEPS``
such groups in a row end the run with a one-line reason and exit 2, like cross-talk in realtime
(``RxSupervisor.second_sender``); so do ``CONFLICT_STEPS`` frames with a valid CRC on the node's own ids
that it did not send (``Endpoint.counts.valid_foreign``: the other side of the same), and a twin of the
node's own kind (``Endpoint.counts.twins``), checked while a step waits, not only once it completes.
Without this both stalled until the peer timeout and ended blaming a silent peer.

Peer silence: the master counts the time since the last complete answer, the follower the time since
the last valid marker; frames that fail their checks, or ids the node does not expect, keep nobody
alive. ``timeout_s`` then ends the run with a one-line reason (exit code 3, ``EXIT_PEER``, when the peer
never came or the follower went silent mid-run; a follower whose master stopped ends with 0).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from hilbus.bus.codec import Decoded, Rejected
from hilbus.bus.supervision import RxSupervisor
from hilbus.contract.messages import LOCKSTEP_MESSAGES, MARKER_SIGNALS, STEP, STEP_ACK
from hilbus.exit_codes import EXIT_OK, EXIT_PEER, EXIT_USAGE
from hilbus.runtime.app import NodeApp, RunResult, after_send
from hilbus.runtime.endpoint import Endpoint
from hilbus.runtime.peer import PeerWatch
from hilbus.runtime.receive import Receiver
from hilbus.runtime.schedule import BASE_PERIOD_S, Schedule

#: lockstep frame timestamps [s]: this fixed epoch plus k * 1 ms at step k (2000-01-01T00:00:00Z, Unix time).
#: Not zero, so that log tools date the log sensibly (can-utils ``log2asc`` takes ``tv_sec == 0`` for "no
#: start yet", python-can's .asc/.blf writers date it); fixed, so that the logs stay the same run to run.
LOCKSTEP_EPOCH_S = 946_684_800.0
LOCKSTEP_EPOCH_UTC = "2000-01-01T00:00:00Z"

RETRANSMIT_S = 0.05  #: master: resend step k when the answer takes longer [s]
#: groups in a row holding two different frames of one message that end the run: the peer sends one per step
#: and resends the same bytes, so that is a second sender. One such group is legitimate (a follower that died
#: mid-answer and its restarted successor: their frames of one step differ once, then the resend is clean)
CONFLICT_STEPS = 3
POLL_S = 0.05  #: follower: receive poll, so a stop request is seen quickly [s]
SPIN_S = 0.002  #: a node process polls this long before blocking: the peer's answer comes within it [s]

_DATA, _MARKER = 1, 2

#: one step's frames as they were kept, each with its decoded form when it was decoded on arrival
KeptFrames = list[tuple[can.Message, Decoded | Rejected | None]]
#: frames a node sent for a step with their message names, kept to resend the same bytes
SentFrames = list[tuple[can.Message, str]]


@dataclass(frozen=True)
class LockstepOptions:
    """How a lockstep role waits, resends and gives up."""

    period_s: float = BASE_PERIOD_S
    retransmit_s: float = RETRANSMIT_S
    timeout_s: float | None = None  #: end when the peer sent no valid marker for this long
    bus_spec: str = ""
    #: poll the bus this long before blocking: no wake-up latency while the peer computes. Worth it for a node
    #: process with a core to itself (the command lines use SPIN_S); harmful for two nodes that are threads
    #: of one process (each spin holds the GIL), so 0 by default
    spin_s: float = 0.0


class _Framer:
    """Sorts a node's received frames into the peer's data frames, its marker, and the rest, and keeps
    the data frames since the last marker: one per message. A second copy with the same bytes is a
    retransmission (ignored); one with other bytes means frames of two answers are mixed, and the group is
    refused at the marker (the peer resends). Without a transport model each frame is decoded as it arrives
    (``sequence=False``: the counters are checked only once the step is complete), so little is left to do
    when the marker comes."""

    def __init__(self, receiver: Receiver, marker: str) -> None:
        codec = receiver.codec
        self.codec = codec
        self.receiver = receiver
        self.predecode = receiver.model is None
        self.kinds: dict[int, int] = {s.frame_id: _DATA for n, s in codec.rx.items() if n not in LOCKSTEP_MESSAGES}
        self.kinds[codec.rx[marker].frame_id] = _MARKER
        self.index_signal, self.frames_signal = MARKER_SIGNALS[marker]
        peer_contract = codec.contract_rx
        self.contract_frame = codec.rx[peer_contract[0]].frame_id if peer_contract is not None else None
        self.frames: dict[int, tuple[can.Message, Decoded | Rejected | None]] = {}
        self.mixed = False
        self.names = {s.frame_id: n for n, s in codec.rx.items()}
        self.contested: set[int] = set()  #: ids with two different frames since the last marker
        self.conflict_streak = 0  #: complete-looking groups in a row refused for a contested id
        self.conflicts: Counter[str] = Counter()  #: refused groups per contested message, over the run

    def sort(self, msg: can.Message, now: float) -> tuple[int, int] | None:
        """Take one received frame: a data frame is kept for the group (a damaged one is counted at ``now``),
        a valid marker gives its (step index, frame count), anything else is counted by the receive path."""
        kind = 0 if msg.is_extended_id else self.kinds.get(msg.arbitration_id, 0)
        if kind == _DATA:
            if msg.arbitration_id == self.contract_frame:  # checked on arrival: a mismatch may never complete a step
                contract = self.codec.decode(msg, sequence=False)
                if isinstance(contract, Decoded):
                    self.receiver.supervisor.check_contract(contract, now)
            damaged = self._add(msg)
            if damaged is not None:
                self.receiver.supervisor.on_frame(damaged, now)
            return None
        got = self._marker(msg) if kind == _MARKER else None
        if got is None:
            self.receiver.account(msg, now)
        return got

    def _add(self, msg: can.Message) -> Rejected | None:
        """Keep a data frame for the group; a damaged one (length, CRC) is returned for the count instead."""
        if self.predecode:
            pre: Decoded | Rejected | None = self.codec.decode(msg, sequence=False)
            if isinstance(pre, Rejected) and pre.reason != "range":
                return pre
        else:
            pre = None
            damaged = self.codec.damaged(msg)
            if damaged is not None:
                return damaged
        held = self.frames.setdefault(msg.arbitration_id, (msg, pre))
        if held[0] is not msg and held[0].data != msg.data:
            self.mixed = True
            self.contested.add(msg.arbitration_id)
        return None

    def _marker(self, msg: can.Message) -> tuple[int, int] | None:
        """(step index, frame count) of a valid marker, or None (rejected: the caller counts it)."""
        d = self.codec.decode(msg, sequence=False)
        if not isinstance(d, Decoded):
            return None
        return int(d.signals[self.index_signal]), int(d.signals[self.frames_signal])

    def take(self, n: int, now: float) -> KeptFrames | None:
        """The frames since the last marker if they are one each of exactly n messages; starts anew. Two
        different frames of one message refuse the group (the peer resends); ``CONFLICT_STEPS`` such groups
        in a row make the supervision end the run (:meth:`RxSupervisor.second_sender`)."""
        frames, mixed, contested = list(self.frames.values()), self.mixed, self.contested
        self.clear()
        if contested:
            self.conflict_streak += 1
            for frame_id in contested:
                self.conflicts[self.names[frame_id]] += 1
            if self.conflict_streak >= CONFLICT_STEPS:
                name = self.names[min(contested)]
                what = f"{self.conflict_streak} lockstep steps in a row held two different {name} frames"
                self.receiver.supervisor.second_sender(what, now)
            return None
        if mixed or len(frames) != n:
            return None
        self.conflict_streak = 0
        return frames

    def clear(self) -> None:
        """Forget the frames since the last marker (a stale or repeated marker closed them)."""
        self.frames = {}
        self.mixed = False
        self.contested = set()

    def deliver(self, k: int, now: float, frames: KeptFrames) -> None:
        """A complete step's frames to the receive path (decoded already, or through the transport model)."""
        if self.predecode:
            self.receiver.take_decoded(k, now, frames)
        else:
            self.receiver.take(k, now, [msg for msg, _ in frames])


@dataclass
class _Link:
    """What a lockstep role works with: its side of the bus, the marker framing, the peer watch, its counts."""

    endpoint: Endpoint
    framer: _Framer
    watch: PeerWatch
    options: LockstepOptions
    stop: threading.Event
    stats: Counter[str] = field(default_factory=Counter)


def _check_own_ids(endpoint: Endpoint, sup: RxSupervisor, now: float) -> None:
    """While a step waits (a second bench's frames stall the steps, so no ``update()`` meanwhile): a twin of
    this node's kind, or ``CONFLICT_STEPS`` valid frames of another sender on the node's own ids, end the run."""
    sup.check_twins(now)
    valid = endpoint.counts.valid_foreign
    if valid and valid.total() >= CONFLICT_STEPS and sup.refusal is None:
        per = ", ".join(f"{n}×{c}" for n, c in sorted(valid.items()))
        sup.second_sender(f"valid frames on this node's own ids that it did not send ({per})", now)


def _await_answer(link: _Link, frames: SentFrames, k: int, last_progress: float) -> KeptFrames | None:
    """Master: wait for the follower's complete answer to step k, resending the step every ``retransmit_s``;
    None when stopped or when the follower has been silent for ``timeout_s`` since ``last_progress``."""
    endpoint, framer, watch, stats, options = link.endpoint, link.framer, link.watch, link.stats, link.options
    stop, t_k = link.stop, k * options.period_s
    sent_at = time.monotonic()
    while not stop.is_set():
        msg = endpoint.recv(max(0.0, sent_at + options.retransmit_s - time.monotonic()))
        now = time.monotonic()
        if now - sent_at >= options.retransmit_s:  # checked whatever arrives: junk must not keep us waiting
            silent = now - last_progress
            if watch.expired(silent):
                return None
            what = f"no {STEP_ACK}" if k == 0 else f"no answer to step {k}"
            watch.report(silent, f"{what} ({stats['resends']} resends)", framer.receiver.supervisor)
            for frame, name in frames:
                endpoint.send_message(frame, name, resend=True)
            stats["resends"] += 1
            sent_at = now
        got = None if msg is None else framer.sort(msg, t_k)
        sup = framer.receiver.supervisor
        _check_own_ids(endpoint, sup, t_k)
        if sup.refusal is not None:
            return None
        if got is None:
            continue
        if got[0] != k:
            framer.clear()
            stats["stale"] += 1
            continue
        answer = framer.take(got[1], t_k)
        stats["incomplete" if answer is None else "answered"] += 1
        if answer is not None:
            return answer
        if sup.refusal is not None:
            return None
    return None


def run_master(
    app: NodeApp,
    endpoint: Endpoint,
    receiver: Receiver,
    options: LockstepOptions,
    stop: threading.Event | None = None,
    out: Callable[[str], None] = print,
    peer: str = "ECU",
) -> RunResult:
    """Run ``app`` as the time master until it is done, stopped, or the follower is silent too long."""
    stop = stop or threading.Event()
    dt = options.period_s
    sup = receiver.supervisor
    schedule = Schedule.from_specs(endpoint.codec.tx, dt)
    watch = PeerWatch(app.name, peer, options.bus_spec, app.peer_hint("lockstep"), options.timeout_s, out)
    link = _Link(endpoint, _Framer(receiver, STEP_ACK), watch, options, stop)
    index_name, frames_name = MARKER_SIGNALS[STEP]
    k = 0
    endpoint.sim_clock = lambda: LOCKSTEP_EPOCH_S + k * dt
    endpoint.defer_log, endpoint.spin_s = True, options.spin_s
    sup.start = 0.0
    sup.foreign = endpoint.counts.foreign  # frames on own ids it did not send: reported with the E2E faults
    sup.twins = endpoint.counts.twins
    start = last_progress = time.monotonic()
    outputs = app.cycle(0, 0.0, sup, 0)
    code, reason = 0, f"{app.name}: stopped"
    while not app.done and not stop.is_set():
        frames = endpoint.send_due(outputs, schedule.due(k))
        marker = endpoint.send(STEP, {index_name: k, frames_name: len(frames)})
        frames.append((marker, STEP))
        after_send(app)  # the master's bookkeeping and the log while the follower computes
        endpoint.flush_log()
        answer = _await_answer(link, frames, k, last_progress)
        if answer is not None:
            last_progress = time.monotonic()
            link.framer.deliver(k, k * dt, answer)
            sup.update(k * dt)
        if sup.refusal is not None:
            endpoint.send_contract_id()
            code, reason = EXIT_USAGE, f"{app.name}: {sup.refusal}"
            break
        if answer is None:
            if not stop.is_set():
                code = EXIT_PEER
                reason = watch.never_came() if link.stats["answered"] == 0 else watch.went_silent(f"at step {k}")
            break
        k += 1
        outputs = app.cycle(k, (k - 1) * dt, sup, 1)
    after_send(app)
    endpoint.flush_log()
    link.stats.update(link.framer.conflicts and {"conflicts": link.framer.conflicts.total()})
    if app.done:
        reason = f"{app.name}: done"
    return RunResult(code, reason, "lockstep", k, time.monotonic() - start, None, dict(link.stats))


def _serve(app: NodeApp, link: _Link, schedule: Schedule, j: int, last: int | None, frames: KeptFrames) -> SentFrames:
    """Follower: compute step j once on its complete frames, send the outputs due and ``HIL_StepAck``;
    returns what was sent, kept to answer a repeated ``HIL_Step(j)`` with the same bytes."""
    endpoint, sup, dt = link.endpoint, link.framer.receiver.supervisor, link.options.period_s
    if last is None:
        sup.start = j * dt
    elif j != last + 1:
        link.stats["gaps"] += 1
    t = j * dt
    link.framer.deliver(j, t, frames)
    sup.update(t)
    if sup.all_received(app.start_messages):
        outputs = app.cycle(j, t, sup, 0 if last is None else j - last)
    else:  # a follower that joins mid-run waits for one frame of every message (10 ms ones included)
        outputs = app.idle(t, sup)
    stored = endpoint.send_due(outputs, schedule.due(j))
    index_name, frames_name = MARKER_SIGNALS[STEP_ACK]
    ack = endpoint.send(STEP_ACK, {index_name: j, frames_name: len(stored)})
    stored.append((ack, STEP_ACK))
    after_send(app)
    endpoint.flush_log()
    return stored


def _answer_again(link: _Link, j: int, last: int, stored: SentFrames) -> None:
    """Follower: a marker of a step already served. The last one again means the master missed our answer:
    the same bytes again, never a second computation; an older one is stale."""
    link.framer.clear()
    if j == last:
        for frame, name in stored:
            link.endpoint.send_message(frame, name, resend=True)
        link.stats["resends"] += 1
    else:
        link.stats["stale"] += 1


def run_follower(
    app: NodeApp,
    endpoint: Endpoint,
    receiver: Receiver,
    options: LockstepOptions,
    stop: threading.Event | None = None,
    out: Callable[[str], None] = print,
    peer: str = "plant",
) -> RunResult:
    """Serve the master's steps until stopped, or until it has sent no valid marker for ``timeout_s``."""
    stop = stop or threading.Event()
    dt = options.period_s
    sup = receiver.supervisor
    schedule = Schedule.from_specs(endpoint.codec.tx, dt)
    watch = PeerWatch(app.name, peer, options.bus_spec, app.peer_hint("lockstep"), options.timeout_s, out)
    link = _Link(endpoint, _Framer(receiver, STEP), watch, options, stop)
    stats = link.stats
    last: int | None = None
    stored: SentFrames = []
    endpoint.sim_clock = lambda: LOCKSTEP_EPOCH_S + (0 if last is None else last + 1) * dt
    endpoint.defer_log, endpoint.spin_s = True, options.spin_s
    sup.foreign = endpoint.counts.foreign  # frames on own ids it did not send: reported with the E2E faults
    sup.twins = endpoint.counts.twins
    start = last_marker = time.monotonic()
    code, reason = 0, f"{app.name}: stopped"
    while not stop.is_set():
        msg = endpoint.recv(POLL_S)
        now = time.monotonic()
        if last is None:
            watch.report(now - start, f"no valid {STEP}", sup)
        if watch.expired(now - last_marker):  # checked whatever arrives: junk keeps nobody alive
            if last is None:
                code, reason = EXIT_PEER, watch.never_came()
            else:  # the master finished (or died) after a step: the follower's run is over
                code, reason = EXIT_OK, watch.went_silent(f"after step {last}")
            break
        t_next = (0 if last is None else last + 1) * dt
        got = None if msg is None else link.framer.sort(msg, t_next)
        _check_own_ids(endpoint, sup, t_next)
        if sup.refusal is not None:  # another DBC or cross-talk: refuse, tell it ours
            endpoint.send_contract_id()
            code, reason = EXIT_USAGE, f"{app.name}: {sup.refusal}"
            break
        if got is None:
            continue
        j, n = got
        last_marker = now
        if last is not None and j <= last:
            if j == 0 and last > 0:
                code, reason = (
                    EXIT_PEER,
                    (
                        f"{app.name}: the {peer} restarted (step 0 after step {last}), or a second {peer} is on "
                        f"this bus; start the {app.name} again for a fresh run, each run on its own --bus udp:PORT"
                    ),
                )
                break
            _answer_again(link, j, last, stored)
            continue
        frames = link.framer.take(n, t_next)
        if frames is None:  # a frame of this step was lost (or another sender's came): wait for the resend
            stats["incomplete"] += 1
            continue
        stored = _serve(app, link, schedule, j, last, frames)
        last = j
        stats["steps"] += 1
    endpoint.flush_log()
    stats.update(link.framer.conflicts and {"conflicts": link.framer.conflicts.total()})
    return RunResult(code, reason, "lockstep", stats["steps"], time.monotonic() - start, None, dict(stats))
