"""A node's side of the bus: send through the codec and log, receive and drop own echoes.

Both nodes use it the same way: ``send(name, signals)`` encodes (counter + CRC filled by the codec),
sends, logs and counts; ``recv(timeout)`` returns the next checked frame from the peer
(``Decoded`` or ``Rejected``, for the node's ``RxSupervisor`` to account) or None. Own frames echoed
back (udp_multicast on Linux) are skipped and counted; so are packets python-can cannot unpack.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from hilbus.bus.codec import Decoded, Rejected


@dataclass
class RunResult:
    """How a node run ended: exit code (0 done or stopped, 2 peer missing), one-line reason, summary."""

    exit_code: int
    reason: str
    summary: list[str] = field(default_factory=list)
    steps: int = 0


@dataclass
class TxCounts:
    """Frames sent and resent (lockstep retransmissions) per message; echoes and undecodable packets."""

    sent: Counter = field(default_factory=Counter)
    resent: Counter = field(default_factory=Counter)
    echoes: int = 0
    undecodable: int = 0


class NodeIO:
    """Bus + codec + optional log for one node.

    Frame timestamps (what the log shows): in realtime, wall time at send and the bus's receive time;
    in lockstep the node sets ``sim_clock`` to the simulated step time and every frame, sent or
    received, is stamped with it, so the log is the same run to run and on every backend.
    """

    def __init__(self, bus: can.BusABC, codec: Any, log: Any = None) -> None:
        self.bus = bus
        self.codec = codec
        self.log = log
        self.sim_clock: Callable[[], float] | None = None
        self.counts = TxCounts()

    def _now(self) -> float:
        return self.sim_clock() if self.sim_clock is not None else time.time()

    def send_message(self, msg: can.Message, name: str, resend: bool = False) -> None:
        """Send an encoded frame; a resend (lockstep retransmission) keeps its bytes and alive counter."""
        msg.timestamp = self._now()
        self.bus.send(msg)
        if self.log is not None:
            self.log.log(msg)
        (self.counts.resent if resend else self.counts.sent)[name] += 1

    def send(self, name: str, signals: dict[str, Any]) -> can.Message:
        """Encode and send ``name``; returns the frame (lockstep nodes keep it for resending)."""
        msg = self.codec.encode(name, signals, timestamp=self._now())
        self.send_message(msg, name)
        return msg

    def recv(self, timeout: float | None) -> Decoded | Rejected | None:
        """Next checked frame from the peer within ``timeout`` s; None on timeout, an echo or a bad packet."""
        try:
            msg = self.bus.recv(timeout=timeout)
        except can.CanOperationError:  # e.g. a foreign packet on the udp group:port
            self.counts.undecodable += 1
            return None
        return None if msg is None else self._accept(msg)

    def drain(self) -> list[Decoded | Rejected]:
        """Every checked frame already waiting (non-blocking)."""
        out = []
        while True:
            try:
                msg = self.bus.recv(timeout=0.0)
            except can.CanOperationError:
                self.counts.undecodable += 1
                continue
            if msg is None:
                return out
            result = self._accept(msg)
            if result is not None:
                out.append(result)

    def _accept(self, msg: can.Message) -> Decoded | Rejected | None:
        if self.codec.own(msg):
            self.counts.echoes += 1
            return None
        if self.sim_clock is not None:
            msg.timestamp = self.sim_clock()
        if self.log is not None:
            self.log.log(msg)
        return self.codec.decode(msg)

    def tx_lines(self) -> list[str]:
        """Resends, echoes and undecodable packets, for the exit summary (when any)."""
        lines = []
        if self.counts.resent:
            lines.append(
                "lockstep resends: " + ", ".join(f"{n}×{c}" for n, c in sorted(self.counts.resent.items()))
            )
        if self.counts.echoes:
            lines.append(f"own echoes ignored: {self.counts.echoes}")
        if self.counts.undecodable:
            lines.append(f"undecodable packets: {self.counts.undecodable}")
        return lines
