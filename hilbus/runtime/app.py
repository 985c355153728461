"""The seam between the node runtime and a node: what a node gives (a step hook) and what a run returns.

A node (the ECU, the plant emulator, a test stand-in) implements :class:`NodeApp`; the runtime
(``hilbus.runtime.realtime`` or ``hilbus.runtime.lockstep``) owns the loop: the clock or the step
protocol, receiving and checking frames, the receive supervision, peer silence, the waiting report, and
sending each output at its DBC cycle time.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

from hilbus.bus.supervision import RxSupervisor

#: message name -> signal name -> value (DBC engineering units), as ``Codec.encode`` takes it
Outputs = Mapping[str, Mapping[str, float]]


class NodeApp(Protocol):
    """A node as the runtime drives it."""

    #: program name, the prefix of every line the runtime prints for it ("ecu", "plant-emulator")
    name: str
    #: RX messages whose first valid frames start the node's run in realtime (until then :meth:`idle`)
    start_messages: tuple[str, ...]

    def idle(self, t_s: float, rx: RxSupervisor) -> Outputs | None:
        """Realtime, before the peer is there: what to send meanwhile (None: nothing)."""
        ...

    def cycle(self, k: int, t_s: float, rx: RxSupervisor, elapsed: int) -> Outputs | None:
        """Cycle k of the run, on the values received so far (``rx.view(t_s)``, ages ``rx.age``).
        ``elapsed``: base cycles since the previous call (0 on the first; more than 1 after an overrun in
        realtime). Returns the signals of the messages to send (those due now are sent)."""
        ...

    @property
    def done(self) -> bool:
        """True when the node has finished its run (the plant after its last step)."""
        ...

    def peer_hint(self, mode: str) -> str:
        """How to start the missing peer, for the waiting report (e.g. "start `ecu run --bus ...`")."""
        ...


def after_send(app: object) -> None:
    """Run a node's deferred bookkeeping (``after_send()``, optional) once a cycle's frames are out."""
    hook = getattr(app, "after_send", None)
    if hook is not None:
        hook()


@dataclass
class RunResult:
    """How a node run ended: exit code (``hilbus.exit_codes``: 0 done or stopped, 2 a peer on another DBC,
    3 the peer missing, silent or restarted), one-line reason, and what the summary needs."""

    exit_code: int
    reason: str
    mode: str
    steps: int = 0
    wall_s: float = 0.0
    clock: Mapping[str, float] | None = None  #: realtime: CycleClock.stats()
    protocol: dict[str, int] = field(default_factory=dict)  #: lockstep: resends, incomplete steps, restarts, ...
