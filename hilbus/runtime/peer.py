"""Peer silence and the waiting report, the same for the realtime loop and both lockstep roles."""

from __future__ import annotations

from collections.abc import Callable

from hilbus.bus.supervision import RxSupervisor

FIRST_REPORT_S = 2.0  #: first "waiting for the peer" report after this long [s]
REPORT_EVERY_S = 10.0  #: then again this often, each saying what did arrive [s]


class PeerWatch:
    """Tells when the peer counts as silent (no *valid* frame from it, whatever else arrives) and prints
    the waiting report while it has not appeared: once after ``first_report_s``, then every
    ``report_every_s``, each naming what arrived instead (rejected frames, foreign ids)."""

    def __init__(
        self,
        node: str,
        peer: str,
        bus_spec: str,
        hint: str,
        timeout_s: float | None,
        out: Callable[[str], None],
        *,
        first_report_s: float = FIRST_REPORT_S,
        report_every_s: float = REPORT_EVERY_S,
    ) -> None:
        self.node, self.peer, self.hint = node, peer, hint
        self.where = bus_spec or "the bus"
        self.timeout_s = timeout_s
        self.out = out
        self.next_report = first_report_s
        self.report_every_s = report_every_s

    def report(self, waited_s: float, missing: str, rx: RxSupervisor) -> None:
        """Print the waiting report if one is due after ``waited_s`` seconds without the peer."""
        if waited_s < self.next_report:
            return
        self.next_report = waited_s + self.report_every_s
        seen = rx.seen_line()
        got = f"; seen instead: {seen}" if seen else ""
        self.out(
            f"{self.node}: waiting for the {self.peer} on {self.where} for {waited_s:.0f} s: {missing}{got} "
            f"({self.hint})"
        )

    def expired(self, silent_s: float) -> bool:
        """True when the peer has been silent for the timeout (never, without one)."""
        return self.timeout_s is not None and silent_s >= self.timeout_s

    def never_came(self) -> str:
        """Reason line: the peer never appeared within the timeout."""
        return f"{self.node}: no {self.peer} on {self.where} within {self.timeout_s:g} s; {self.hint}"

    def went_silent(self, detail: str) -> str:
        """Reason line: the peer stopped answering."""
        return f"{self.node}: {self.peer} silent for {self.timeout_s:g} s {detail}; stopping"
