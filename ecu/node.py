"""The ECU as a bus node: the step hook the node runtime drives (realtime loop or lockstep follower).

Each cycle :class:`EcuApp` reads the latest valid plant values and their age from the receive
supervision, hands both to the controller (whose input monitor holds, enters the safe state or
recovers: ``ecu/input_monitor.py``), and returns the commands and the status to send. The runtime calls
it only once every plant message has arrived (``start_messages``); until then the ECU sends nothing, so
an ECU that starts (or restarts) mid-drive begins from a complete set of inputs while the plant's
actuator drivers hold their last commands.

Fault.E2E_ERROR (ECU_Status.FaultE2E) is the node's own. It is set while a plant measurement message is
INVALID or INIT in its E2E state machine (repeated, out-of-sequence or corrupted frames: its values are not
used; ``hilbus.bus.e2e``), on any foreign frame on one of the ECU's own ids (another sender: an intruder),
and on CRC or length rejects of the plant's frames, debounced (``E2E_SET_REJECTS`` within
``E2E_WINDOW_CYCLES`` computed cycles). It clears when no message is INVALID and no reject or foreign
frame came within the last ``E2E_WINDOW_CYCLES`` cycles.

With a ``recorder`` (``ecu run --report DIR``: ecu.csv) the node records ``Ecu.signals()`` of every computed
cycle k at t_s = k*dt (realtime: with the wall clock), once the cycle's frames are out (``after_send``).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

from hilbus.bus.supervision import RxSupervisor
from hilbus.contract import mapping
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.protocols import Controller
from hilbus.contract.signals import Commands, EcuStatus
from hilbus.runtime.app import NodeApp, Outputs

if TYPE_CHECKING:
    from hilbus.runtime.recorder import StepRecorder

E2E_SET_REJECTS = 3  #: Fault.E2E_ERROR is set at this many rejected plant measurement frames ...
E2E_WINDOW_CYCLES = 10  #: ... within this many computed cycles, and cleared after as many clean cycles
#: Reject reasons that count (a repeated counter is a duplicate, not a corruption)
E2E_REASONS = ("crc", "length")


class EcuApp:
    """The ECU as a node of the runtime (a :class:`hilbus.runtime.app.NodeApp`) driving a
    :class:`hilbus.contract.protocols.Controller` (``ecu.Ecu``; tests use stand-ins); it runs until stopped."""

    name = "ecu"
    start_messages = mapping.MEASUREMENT_MESSAGES
    done = False

    def __init__(self, ecu: Controller, bus_spec: str = "", recorder: StepRecorder | None = None) -> None:
        self.ecu = ecu
        self.bus_spec = bus_spec
        self.recorder = recorder
        self._to_record: tuple[int, float | None] | None = None  #: (k, wall time) of a cycle not yet recorded
        self.computed = 0
        #: running total of counted rejects at each of the last E2E_WINDOW_CYCLES computed cycles
        self._e2e_totals: deque[tuple[int, int]] = deque([(0, 0)] * E2E_WINDOW_CYCLES, maxlen=E2E_WINDOW_CYCLES)
        self._e2e_error = False
        self.last_status: EcuStatus | None = None

    def peer_hint(self, mode: str) -> str:
        if self.bus_spec.startswith("virtual"):
            return "a virtual bus joins nodes of one process only: use --bus udp:PORT or vcan0 for two processes"
        return f"start `plant-emulator run --bus {self.bus_spec or '...'} --mode {mode}`"

    def e2e_error(self, rx: RxSupervisor) -> bool:
        """The E2E fault of this cycle (once per computed cycle): a measurement message INVALID, a foreign
        frame on an own id, or debounced CRC/length rejects, within the last E2E_WINDOW_CYCLES cycles."""
        totals = rx.rejected_total
        total, foreign = sum(totals[r] for r in E2E_REASONS), sum(rx.foreign.values())
        then, foreign_then = self._e2e_totals[0]
        recent, recent_foreign = total - then, foreign - foreign_then  # within the last E2E_WINDOW_CYCLES cycles
        self._e2e_totals.append((total, foreign))
        invalid = rx.e2e_invalid(mapping.MEASUREMENT_MESSAGES)
        if recent >= E2E_SET_REJECTS or recent_foreign or invalid:
            self._e2e_error = True
        elif recent == 0:
            self._e2e_error = False
        return self._e2e_error

    def idle(self, t_s: float, rx: RxSupervisor) -> None:
        """Not every plant message has arrived yet: send nothing."""
        return None

    def cycle(self, k: int, t_s: float, rx: RxSupervisor, elapsed: int) -> Outputs | None:
        """One controller cycle on the latest valid inputs and their ages; message -> signals to send."""
        m = mapping.signals_to_measurements(rx.view(t_s))
        commands, status = self.ecu.step(m, mapping.input_ages(rx, t_s), self.e2e_error(rx), max(1, elapsed))
        self.computed += 1
        self.last_status = status
        if self.recorder is not None:
            self._to_record = (k, time.time() if self.recorder.realtime else None)
        return _Outputs(commands, status)

    def after_send(self) -> None:
        """Record the cycle just computed (its frames are out: off the lockstep critical path)."""
        if self._to_record is not None and self.recorder is not None:
            k, wall = self._to_record
            self.recorder.record(k, k * BASE_PERIOD_S, self.ecu.signals(), wall)
            self._to_record = None


class _Outputs(Mapping[str, Mapping[str, float]]):
    """The cycle's commands and status as DBC signals, converted only for the messages actually sent (the
    10 ms ones go out on every 10th cycle)."""

    __slots__ = ("_commands", "_status", "_done")

    def __init__(self, commands: Commands, status: EcuStatus) -> None:
        self._commands, self._status = commands, status
        self._done: dict[str, Mapping[str, float]] = {}

    def __getitem__(self, name: str) -> Mapping[str, float]:
        done = self._done
        if name not in done:
            if name == mapping.STATUS:
                done.update(mapping.status_to_signals(self._status))
            elif name in mapping.COMMAND_MESSAGES:
                done.update(mapping.commands_to_signals(self._commands))
            else:
                raise KeyError(name)
        return done[name]

    def __iter__(self) -> Iterator[str]:
        return iter((*mapping.COMMAND_MESSAGES, mapping.STATUS))

    def __len__(self) -> int:
        return len(mapping.COMMAND_MESSAGES) + 1


if TYPE_CHECKING:

    def _ecu_app_is_a_node_app(app: EcuApp) -> NodeApp:
        """Static check only: mypy fails here if ``EcuApp`` drifts from the runtime's NodeApp Protocol."""
        return app
