"""A node's side of the bus: send through the codec and the log, receive raw frames without own echoes.

``send(name, signals)`` encodes (counter and CRC filled by the codec), sends, logs and counts;
``recv(timeout)`` / ``drain()`` return the raw frames from other senders, logged as they arrive. Checking
them (E2E, counters, ranges) is the receive path's job (``hilbus.runtime.receive``), after the transport
model if one is configured. Own frames echoed back (udp_multicast on Linux) and packets python-can cannot
unpack are skipped and counted. A frame on one of the node's own ids is an echo only if it has the bytes
of one of the node's last ``ECHO_MEMORY`` frames on that id (the E2E counter and CRC make each of those
unique); any other is a *foreign* frame, another sender on this node's id (an intruder, a second bench on
the same udp port, a node started twice): never used, counted per message in ``counts.foreign``, which the
receive supervision reports. A replay of the node's latest frames cannot be told from an echo this way.

``send_due`` sends the node's contract id message (``Codec.contract_tx``) whenever it is due, whatever
the node's outputs, so the peer can check both DBCs agree from start-up on, and out of its period when the
codec asks for an early SecOC challenge (``Codec.early_challenge``).

Lockstep polls (``spin_s``), offering its core to other runnable tasks between two empty polls. On
python-can's ``udp_multicast`` a poll reads its socket directly (the bus's ``_multicast._socket``,
python-can 4.x) and unpacks python-can's own wire format: one syscall instead of select + recvmsg. Sending
there writes python-can's datagram (``hilbus.runtime.udp_wire``: the same bytes as its ``pack_message``)
straight to the socket, and remembers it, so that an own echo is known by its bytes before it is unpacked
(one that is not, e.g. after python-can packed the frame itself, is still told by its data bytes as
above). Where those attributes are missing, python-can's ``send`` and ``recv(0)`` are used
(``tests/bus/test_bus_open.py`` checks the fast path is taken).
"""

from __future__ import annotations

import os
import socket
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import can
import msgpack
from can.interfaces.udp_multicast import UdpMulticastBus
from e2e.p11 import e2e_p11_check

from hilbus.bus.codec import Codec
from hilbus.runtime.app import Outputs
from hilbus.runtime.udp_wire import DatagramPacker, SentMemory


class FrameLog(Protocol):
    """What the endpoint needs of a bus log (``hilbus.bus.log.BusLog``)."""

    def log(self, msg: can.Message) -> None: ...


@dataclass
class TxCounts:
    """Frames sent and resent (lockstep retransmissions) per message; echoes and undecodable packets."""

    sent: Counter[str] = field(default_factory=Counter)
    resent: Counter[str] = field(default_factory=Counter)
    received: int = 0
    echoes: int = 0
    undecodable: int = 0
    foreign: Counter[str] = field(default_factory=Counter)  #: frames on own ids this node did not send
    #: frames that show a second node of this kind with this DBC on the bus (cross-talk; the receive supervision
    #: ends the run): foreign frames of the own contract id message with this node's contract id and a valid
    #: E2E CRC. (A twin started at the same instant sends the very same bytes: those pass for echoes.)
    twins: Counter[str] = field(default_factory=Counter)
    #: foreign frames with the length and a valid E2E CRC of the own message: another sender with this DBC (in
    #: lockstep that ends the run: its frames would mix into the peer's steps), not junk
    valid_foreign: Counter[str] = field(default_factory=Counter)


ECHO_MEMORY = 8  #: sent frames remembered per own id to recognise their echoes
#: between two empty polls the spinning node offers its core to whatever else is runnable there (the peer
#: node, another job): on this 2-core VM under a load average of 5-6 from other jobs, a 5 s lockstep drive
#: took 54 s wall spinning without it, 18 s with it, 21 s blocking at once (no spin); idle it costs one
#: cheap syscall per poll
_yield: Callable[[], None] = getattr(os, "sched_yield", lambda: None)


class Endpoint:
    """Bus + codec + optional log for one node.

    Frame timestamps (what the log shows): in realtime, wall time at send and the bus's receive time; in
    lockstep the runtime sets ``sim_clock`` to the simulated step time after a fixed epoch
    (``lockstep.LOCKSTEP_EPOCH_S`` + k * 1 ms) and every frame, sent or received, is stamped with it, so the
    log is the same run to run and on every backend.
    """

    def __init__(self, bus: can.BusABC, codec: Codec, log: FrameLog | None = None) -> None:
        self.bus = bus
        self.codec = codec
        self.log = log
        self.sim_clock: Callable[[], float] | None = None
        self.counts = TxCounts()
        self._own = codec.own
        #: lockstep: frames to log are queued and written by :meth:`flush_log` while the peer computes, off the
        #: critical path (their timestamps are the step time, which does not change within a step)
        self.defer_log = False
        self._to_log: list[can.Message] = []
        #: lockstep: poll the bus this long before blocking in :meth:`recv` (no wake-up latency when the peer
        #: answers within it; a core is busy meanwhile, which is what lockstep is for)
        self.spin_s = 0.0
        multicast = getattr(bus, "_multicast", None) if isinstance(bus, UdpMulticastBus) else None
        self._udp_socket = getattr(multicast, "_socket", None)
        self._udp_max = getattr(multicast, "max_buffer", 4096)
        self._udp_destination = getattr(multicast, "_send_destination", None)
        if self._udp_destination is None:
            self._udp_socket = None
        self._packer = DatagramPacker()
        self._own_ids = codec.own_ids
        self._own_names = codec.own_names
        #: the last frames sent per own id: an echo repeats one of them (its datagram, or at least its bytes)
        self._sent = SentMemory(codec.own_ids, ECHO_MEMORY)
        self._recent: dict[int, deque[bytes]] = self._sent.data
        self._contract: tuple[str, dict[str, float]] | None = None
        self._contract_name = codec.contract_tx[0] if codec.contract_tx is not None else None
        self._contract_spec = codec.tx.get(self._contract_name) if self._contract_name is not None else None
        self._contract_id_frame = self._contract_spec.frame_id if self._contract_spec is not None else None
        self._contract_pending: list[bytes] = []  #: foreign frames on the own contract id before the first own one
        if codec.contract_tx is not None and codec.contract_tx[0] in codec.tx:
            self._contract = (codec.contract_tx[0], {codec.contract_tx[1]: codec.contract_id})

    def _now(self) -> float:
        return self.sim_clock() if self.sim_clock is not None else time.time()

    def send_message(self, msg: can.Message, name: str, resend: bool = False) -> None:
        """Send an encoded frame; a resend (lockstep retransmission) keeps its bytes and alive counter."""
        msg.timestamp = self._now()
        datagram = self._send_datagram(msg) if self._udp_socket is not None else b""
        if not datagram:
            self.bus.send(msg)
        if msg.arbitration_id in self._recent and not msg.is_extended_id:
            self._sent.add(msg.arbitration_id, bytes(msg.data), datagram)
            if self._contract_pending and name == self._contract_name:  # foreign ones that came before it
                pending, self._contract_pending = self._contract_pending, []
                for data in pending:
                    self._check_contract_frame(msg.arbitration_id, data)
        if self.log is not None:
            if self.defer_log:
                self._to_log.append(msg)
            else:
                self.log.log(msg)
        (self.counts.resent if resend else self.counts.sent)[name] += 1

    def _send_datagram(self, msg: can.Message) -> bytes:
        """Send ``msg`` on the udp_multicast socket as python-can would (its wire format, the same errors),
        without its per-frame dict and checks; returns the datagram."""
        if msg.is_fd:
            return b""  # python-can decides (it refuses FD frames on a classic bus)
        datagram = self._packer.pack(msg)
        try:
            sent = self._udp_socket.sendto(datagram, self._udp_destination)  # type: ignore[union-attr]
        except OSError as error:
            raise can.CanOperationError("failed to send via socket") from error
        if sent < len(datagram):
            raise can.CanTimeoutError()
        return datagram

    def flush_log(self) -> None:
        """Write the queued frames to the log (lockstep: called while waiting for the peer)."""
        log = self.log
        if log is not None and self._to_log:
            for msg in self._to_log:
                log.log(msg)
            self._to_log.clear()

    def send(self, name: str, signals: Mapping[str, float]) -> can.Message:
        """Encode and send ``name``; returns the frame (lockstep nodes keep it for resending)."""
        msg = self.codec.encode(name, signals, timestamp=0.0)
        self.send_message(msg, name)
        return msg

    def send_due(self, outputs: Outputs | None, names: Iterable[str]) -> list[tuple[can.Message, str]]:
        """Send each of ``names`` the node has outputs for (the messages due this cycle, in that order);
        returns the frames with their names (lockstep keeps them to resend the same bytes)."""
        sent = []
        contract = self._contract
        if contract is not None and self.codec.early_challenge() and contract[0] not in names:
            names = [*names, contract[0]]  # SecOC: a new challenge now for a sender that lost it (its id is last)
        for name in names:
            signals = outputs.get(name) if outputs else None
            if signals is None and contract is not None and name == contract[0]:
                signals = contract[1]
            if signals is not None:
                sent.append((self.send(name, signals), name))
        return sent

    def send_contract_id(self) -> None:
        """Send this node's contract id now (before ending on a mismatch, so the peer learns of it too)."""
        if self._contract is not None:
            self.send(*self._contract)

    def _echo(self, frame_id: int, data: bytes | bytearray | None) -> bool:
        """A frame on an own id: True if it is an echo of a recent own frame, else count it as foreign. On the
        contract id only the latest frame counts (its payload is constant, so its bytes come round every 15
        frames; the echo of one is always read before the next is sent, 100 ms later): a second node of this
        kind started later sends bytes this node sent before, and is to be seen."""
        raw, recent = bytes(data or b""), self._recent[frame_id]
        if raw == recent[-1] if frame_id == self._contract_id_frame and recent else raw in recent:
            self.counts.echoes += 1
            return True
        name = self._own_names[frame_id]
        self.counts.foreign[name] += 1
        spec = self.codec.tx[name]
        if len(raw) == spec.length and e2e_p11_check(bytearray(raw), spec.data_id):
            self.counts.valid_foreign[name] += 1
        if name == self._contract_name:
            self._check_contract_frame(frame_id, raw)
        return False

    def _check_contract_frame(self, frame_id: int, data: bytes) -> None:
        """A foreign frame on the own contract id: counted in ``twins`` if another node of this kind
        with this DBC sent it, i.e. it carries this node's 32-bit contract id (the other signals, the SecOC
        challenge among them, differ from node to node) and its E2E P11 CRC is valid (junk cannot match the
        id by chance). Before this node's first contract id frame is out it is kept until then."""
        recent = self._recent.get(frame_id)
        if not recent:
            if len(self._contract_pending) < ECHO_MEMORY:
                self._contract_pending.append(data)
            return
        spec = self._contract_spec
        if (
            spec is not None
            and len(data) == spec.length
            and self.codec.contract_id_in(data) == self.codec.contract_id
            and e2e_p11_check(bytearray(data), spec.data_id)
        ):
            self.counts.twins[self._own_names[frame_id]] += 1

    def recv(self, timeout: float) -> can.Message | None:
        """The next frame from another sender within ``timeout`` s, or None."""
        now = time.monotonic()
        deadline = now + timeout
        if self.spin_s > 0.0:
            spin_end = min(deadline, now + self.spin_s)
            poll = self._poll
            while True:
                msg = poll()
                if msg is not None:
                    if self._accept(msg):
                        return msg
                elif time.monotonic() >= spin_end:
                    break
                else:
                    _yield()
        while True:
            try:
                msg = self.bus.recv(timeout=max(0.0, deadline - time.monotonic()))
            except can.CanOperationError:  # e.g. a foreign packet on the udp group:port
                self.counts.undecodable += 1
                msg = None
            if msg is None:
                if time.monotonic() >= deadline:
                    return None
                continue
            if self._accept(msg):
                return msg

    def _poll(self) -> can.Message | None:
        """One non-blocking read. On python-can's udp_multicast the datagram is read from its socket and
        unpacked here (python-can's own wire format, ``utils.unpack_message``): no select per poll, no
        message validation, and the node's own echoes dropped before a Message is built."""
        sock = self._udp_socket
        if sock is None:
            try:
                return self.bus.recv(timeout=0.0)
            except can.CanOperationError:
                self.counts.undecodable += 1
                return None
        try:
            data = sock.recv(self._udp_max, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return None
        if data in self._sent.datagrams:  # an own echo, known by its bytes before it is unpacked
            self.counts.echoes += 1
            return None
        try:
            fields = msgpack.unpackb(data, raw=False)
            if fields["arbitration_id"] in self._own_ids and not fields["is_extended_id"]:
                self._echo(fields["arbitration_id"], fields.get("data"))
                return None
            return can.Message(check=False, **fields)
        except Exception:  # a foreign packet on the group:port
            self.counts.undecodable += 1
            return None

    def drain(self) -> list[can.Message]:
        """Every frame from other senders already waiting (non-blocking)."""
        out: list[can.Message] = []
        while True:
            try:
                msg = self.bus.recv(timeout=0.0)
            except can.CanOperationError:
                self.counts.undecodable += 1
                continue
            if msg is None:
                return out
            if self._accept(msg):
                out.append(msg)

    def _accept(self, msg: can.Message) -> bool:
        if self._own(msg):
            self._echo(msg.arbitration_id, msg.data)
            return False
        self.counts.received += 1
        if self.sim_clock is not None:
            msg.timestamp = self.sim_clock()
        if self.log is not None:
            if self.defer_log:
                self._to_log.append(msg)
            else:
                self.log.log(msg)
        return True

    def tx_lines(self) -> list[str]:
        """Resends, echoes and undecodable packets, for the exit summary (when any)."""
        lines = []
        if self.counts.resent:
            lines.append("lockstep resends: " + ", ".join(f"{n}×{c}" for n, c in sorted(self.counts.resent.items())))
        if self.counts.echoes:
            lines.append(f"own echoes ignored: {self.counts.echoes}")
        if self.counts.foreign:
            per = ", ".join(f"{n}×{c}" for n, c in sorted(self.counts.foreign.items()))
            lines.append(f"foreign frames on own ids (not used; intrusion or a second sender): {per}")
        if self.counts.undecodable:
            lines.append(f"undecodable packets: {self.counts.undecodable}")
        return lines
