"""The ECU as a bus node: receive the plant's frames, run the controller, send commands and status.

Two timing modes (the lockstep protocol is described in ``hilbus.runtime.lockstep``):
- ``realtime``: own 1 ms cycle on the monotonic clock with absolute deadlines; each message at its DBC
  cycle time; latest valid values (one-cycle transport delay). The node-level policy: a plant message
  past its receive deadline (``RxSupervisor``, 3 x cycle) sets ``Fault.RX_TIMEOUT`` and the controller
  runs its safe behaviour. Frames of the plant's measurement messages rejected for CRC or length
  set ``Fault.E2E_ERROR``, debounced (``E2E_SET_REJECTS`` within ``E2E_WINDOW_CYCLES`` computed cycles;
  cleared after that many clean cycles); it is reported in ECU_Status.
- ``lockstep``: on ``HIL_Step(k)`` compute exactly once on step k's inputs, send the frames due at k,
  then ``HIL_StepAck(k)``; a repeated ``HIL_Step(k)`` is answered by resending the stored step-k frames.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from hilbus.contract import mapping
from hilbus.runtime.clock import CycleClock
from hilbus.runtime.lockstep import BASE_PERIOD_S, STEP, STEP_ACK, Schedule, StepInbox
from hilbus.runtime.endpoint import NodeIO, RunResult
from hilbus.contract.signals import Fault
from hilbus.cli.summary import lateness_line, traffic_table
from hilbus.bus.supervision import RxSupervisor

WAIT_REPORT_S = 2.0  #: report a missing peer after this long without frames [s]
POLL_S = 0.05  #: lockstep receive poll, so a stop request is seen quickly [s]
E2E_SET_REJECTS = 3  #: Fault.E2E_ERROR is set at this many rejected plant measurement frames ...
E2E_WINDOW_CYCLES = 10  #: ... within this many computed cycles, and cleared after as many clean cycles
#: Reject reasons that count: a lockstep resend repeats its frame's counter (an expected counter_repeat).
E2E_REASONS = ("crc", "length")


class EcuNode:
    """One ECU on one bus handle; ``run_lockstep`` / ``run_realtime`` return a RunResult."""

    def __init__(
        self, io: NodeIO, ecu: Any, *, bus_spec: str = "", out: Callable[[str], None] = print
    ) -> None:
        self.io = io
        self.ecu = ecu
        self.bus_spec = bus_spec
        self.out = out
        codec = io.codec
        self.tx_schedule = Schedule.from_specs(codec.tx)
        self.rx_schedule = Schedule.from_specs(codec.rx)
        self.supervisor = RxSupervisor(codec, start=0.0)
        #: running total of counted rejects at each of the last E2E_WINDOW_CYCLES computed cycles
        self._e2e_totals: deque[int] = deque([0] * E2E_WINDOW_CYCLES, maxlen=E2E_WINDOW_CYCLES)
        self._e2e_error = False

    # -- the control step, the same in both modes -----------------------------------------------
    def rx_faults(self, now_s: float) -> Fault:
        """Node-level receive policy, once per computed cycle: any plant message past its deadline ->
        Fault.RX_TIMEOUT; debounced CRC/length rejects of the plant's messages -> Fault.E2E_ERROR."""
        late = [n for n in self.supervisor.timed_out(now_s) if n in mapping.MEASUREMENT_MESSAGES]
        counts = self.supervisor.counts
        total = sum(
            counts[n].rejected[r] for n in mapping.MEASUREMENT_MESSAGES if n in counts for r in E2E_REASONS
        )
        recent = total - self._e2e_totals[0]  # rejects within the last E2E_WINDOW_CYCLES cycles
        self._e2e_totals.append(total)
        if recent >= E2E_SET_REJECTS:
            self._e2e_error = True
        elif recent == 0:
            self._e2e_error = False
        e2e = Fault.E2E_ERROR if self._e2e_error else Fault.NONE
        return (Fault.RX_TIMEOUT if late else Fault.NONE) | e2e

    def compute(self, now_s: float) -> dict[str, dict[str, Any]]:
        """One controller cycle on the latest valid inputs; returns message -> signals to send."""
        m = mapping.signals_to_measurements(self.supervisor.latest)
        faults = self.rx_faults(now_s)
        commands, status = self.ecu.step(m, rx_faults=faults)
        return {**mapping.commands_to_signals(commands), **mapping.status_to_signals(status)}

    def _peer_hint(self, mode: str) -> str:
        if self.bus_spec.startswith("virtual"):
            return (
                "a virtual bus joins nodes of one process only: use --bus udp:PORT or vcan0 for two processes"
            )
        return f"start `plant-emulator run --bus {self.bus_spec or '...'} --mode {mode}`"

    # -- lockstep -------------------------------------------------------------------------------
    def run_lockstep(self, stop: threading.Event | None = None, timeout_s: float | None = None) -> RunResult:
        """Serve ``HIL_Step`` requests until stopped, or until the plant is silent for ``timeout_s``."""
        stop = stop or threading.Event()
        inbox = StepInbox()
        last_k: int | None = None
        stored: list[tuple[Any, str]] = []
        self.io.sim_clock = lambda: (0 if last_k is None else last_k + 1) * BASE_PERIOD_S
        start = last_rx = time.monotonic()
        reported = False
        reason, code = "ecu: stopped", 0
        while not stop.is_set():
            result = self.io.recv(timeout=POLL_S)
            now = time.monotonic()
            if result is None:
                silent = now - last_rx
                if last_k is None and not reported and silent >= WAIT_REPORT_S:
                    self.out(
                        f"ecu: waiting for the plant on {self.bus_spec or 'the bus'}: no HIL_Step after "
                        f"{silent:.0f} s ({self._peer_hint('lockstep')})"
                    )
                    reported = True
                if timeout_s is not None and silent >= timeout_s:
                    if last_k is None:
                        code, reason = (
                            2,
                            (
                                f"ecu: no plant on {self.bus_spec or 'the bus'} within {timeout_s:g} s; "
                                f"{self._peer_hint('lockstep')}"
                            ),
                        )
                    else:
                        reason = f"ecu: plant silent for {timeout_s:g} s after step {last_k}; stopping"
                    break
                continue
            last_rx = now
            sim_t = (0 if last_k is None else last_k + 1) * BASE_PERIOD_S
            decoded = self.supervisor.on_frame(result, sim_t)
            if decoded is None:
                # A rejected frame; a repeated HIL_Step(k) comes here too (same alive counter).
                if (
                    getattr(result, "name", None) == STEP
                    and last_k is not None
                    and getattr(result, "reason", "") == "counter_repeat"
                ):
                    for msg, name in stored:
                        self.io.send_message(msg, name, resend=True)
                continue
            if decoded.name != STEP:
                inbox.offer(decoded)
                continue
            k = int(decoded.signals[mapping.STEP_SIGNAL])
            if last_k is not None and k == last_k:
                for msg, name in stored:
                    self.io.send_message(msg, name, resend=True)
                continue
            if last_k is not None and k == 0 and last_k > 0:
                code, reason = (
                    2,
                    (
                        f"ecu: the plant restarted (step 0 after step {last_k}); start the ECU again "
                        f"for a fresh run"
                    ),
                )
                break
            if last_k is not None and k != last_k + 1:
                continue  # out of order: the plant resends the step we expect
            if not inbox.has_all(self.rx_schedule.due(k)):
                # Some of step k's inputs were lost; the plant resends the whole step after its timeout.
                # Forget this HIL_Step's counter so the resent one is accepted.
                self.io.codec.resync(STEP)
                continue
            inbox.commit()
            signals = self.compute(k * BASE_PERIOD_S)
            stored = [(self.io.send(name, signals[name]), name) for name in self.tx_schedule.due(k)]
            stored.append((self.io.send(STEP_ACK, mapping.step_ack_to_signals(k)[STEP_ACK]), STEP_ACK))
            last_k = k
        steps = 0 if last_k is None else last_k + 1
        summary = [
            f"ecu lockstep: {steps} steps in {time.monotonic() - start:.2f} s wall",
            traffic_table(self.supervisor, self.io.counts.sent),
        ] + self.io.tx_lines()
        return RunResult(code, reason, summary, steps)

    # -- realtime -------------------------------------------------------------------------------
    def run_realtime(
        self,
        stop: threading.Event | None = None,
        timeout_s: float | None = None,
        duration_s: float | None = None,
    ) -> RunResult:
        """Own fixed cycle until stopped, ``duration_s`` elapsed, or the plant silent for ``timeout_s``."""
        stop = stop or threading.Event()
        self.io.sim_clock = None
        clock = CycleClock(BASE_PERIOD_S)
        clock.start()
        start = time.monotonic()
        self.supervisor.start = 0.0
        last_rx = 0.0
        started = reported = False
        k = k0 = 0
        prev = -1
        reason, code = "ecu: stopped", 0
        while not stop.is_set():
            clock.wait()
            now = time.monotonic() - start
            for result in self.io.drain():
                if self.supervisor.on_frame(result, now) is not None:
                    last_rx = now
            if duration_s is not None and now >= duration_s:
                reason = f"ecu: {duration_s:g} s done"
                break
            if timeout_s is not None and now - last_rx >= timeout_s:
                if started:
                    reason = f"ecu: plant silent for {timeout_s:g} s; stopping"
                else:
                    code, reason = (
                        2,
                        (
                            f"ecu: no plant on {self.bus_spec or 'the bus'} within {timeout_s:g} s; "
                            f"{self._peer_hint('realtime')}"
                        ),
                    )
                break
            if not started:
                if not self.supervisor.all_received(mapping.MEASUREMENT_MESSAGES):
                    if not reported and now >= WAIT_REPORT_S:
                        missing = [
                            n for n in self.supervisor.never_received() if n in mapping.MEASUREMENT_MESSAGES
                        ]
                        self.out(
                            f"ecu: waiting for the plant on {self.bus_spec or 'the bus'} (nothing from "
                            f"{', '.join(missing)}; {self._peer_hint('realtime')})"
                        )
                        reported = True
                    continue
                started = True
                k0 = clock.k  # the ECU's send grid starts with its first computed cycle
            signals = self.compute(now)
            for name in self.tx_schedule.due_since(prev, clock.k - k0):
                self.io.send(name, signals[name])
            prev = clock.k - k0
            k += 1
        summary = [
            f"ecu realtime: {k} control cycles",
            lateness_line(clock.stats()),
            traffic_table(self.supervisor, self.io.counts.sent),
        ] + self.io.tx_lines()
        return RunResult(code, reason, summary, k)
