"""The plant emulator as a bus node: publish measurements, apply the ECU's commands, record true states.

Two timing modes (the lockstep protocol is described in ``hilbus.runtime.lockstep``):
- ``lockstep``: the plant is the time master. At step k it sends the frames due at k, then
  ``HIL_Step(k)``, and advances only when ``HIL_StepAck(k)`` and every ECU frame due at k arrived,
  resending step k (same bytes) when the answer takes longer than ``retransmit_s``.
- ``realtime``: own 1 ms cycle with absolute deadlines, latest valid commands (one-cycle transport
  delay). Node-level policy on an ECU-command timeout: the last commands are held for the receive
  deadline (``RxSupervisor``, 3 x cycle), then de-energised (solenoid 0 A, engine torque request 0,
  synchronizer torque 0, gear request held), recorded as an event.
"""

from __future__ import annotations

import csv
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import IO, Any

from hilbus.contract import mapping
from hilbus.runtime.clock import CycleClock
from hilbus.runtime.lockstep import BASE_PERIOD_S, STEP, STEP_ACK, Schedule, StepInbox
from hilbus.runtime.endpoint import NodeIO, RunResult
from hilbus.contract.signals import Commands
from hilbus.cli.summary import lateness_line, traffic_table
from hilbus.bus.supervision import RxSupervisor
from plant_emulator.kpi import KpiRecorder

WAIT_REPORT_S = 2.0  #: report a missing ECU after this long without an answer [s]
RETRANSMIT_S = 0.05  #: lockstep: resend step k when the ECU's answer takes longer [s]


@dataclass(frozen=True)
class NodeEvent:
    """Something the plant node did by itself (de-energising on an ECU timeout, recovering)."""

    t: float
    kind: str
    detail: str


def _cell(value: Any) -> Any:
    """CSV cell: floats by repr (shortest exact round trip: equal files mean equal numbers)."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, float):
        return repr(value)
    return value


FLUSH_EVERY = 100  #: truth.csv is flushed every this many rows (0.1 s simulated), so a hard kill loses little


def _parse(cell: str) -> Any:
    """A truth.csv cell back to its value: int, float (written by repr: exact) or string."""
    for kind in (int, float):
        try:
            return kind(cell)
        except ValueError:
            pass
    return cell


class TruthRecorder:
    """The plant's true states per step, streamed to CSV: step, t_s, [bus_time_s], truth fields.

    ``t_s`` is the simulated time. In lockstep it is also the bus time base: every frame in the log
    is stamped with its step's time. In realtime ``bus_time_s`` is the wall clock at the step, the
    time base of the log there.

    Rows go to the file as they come (flushed every ``flush_every`` rows); per step, memory keeps only
    the KPI signals (``kpi``, a ``plant_emulator.kpi.KpiRecorder`` fed with every row after the first,
    i.e. the state after each step, as the in-process runner records it). ``keep_rows`` (default: only
    when there is no file) also keeps the rows in memory, for tests; with a file, ``rows`` reads it back.
    """

    def __init__(
        self, path: str | Path | None, realtime: bool, *, keep_rows: bool | None = None,
        flush_every: int = FLUSH_EVERY,
    ) -> None:
        self.realtime = realtime
        self.path = Path(path) if path is not None else None
        self._file: IO[str] | None = open(path, "w", newline="") if path is not None else None
        self._writer: Any = None
        keep = path is None if keep_rows is None else keep_rows
        self._kept: list[dict[str, Any]] | None = [] if keep else None
        self.flush_every = max(1, flush_every)
        self.n_rows = 0
        self.kpi: KpiRecorder | None = None  #: None when the plant's truth lacks the KPI signals (a stand-in)
        self._kpi_checked = False

    def record(self, step: int, t_s: float, truth: dict[str, Any], bus_time_s: float | None = None) -> None:
        """Add one row: write it, feed the KPI signals, keep it only if asked to."""
        row = {"step": step, "t_s": t_s, **({"bus_time_s": bus_time_s} if self.realtime else {}), **truth}
        if self._kept is not None:
            self._kept.append(row)
        if self._file is not None:
            if self._writer is None:
                self._writer = csv.writer(self._file, lineterminator="\n")
                self._writer.writerow(list(row))
            self._writer.writerow([_cell(v) for v in row.values()])
            if (self.n_rows + 1) % self.flush_every == 0:
                self._file.flush()
        if self.n_rows >= 1:  # row 0 is the initial state; the KPIs take the state after each step
            if not self._kpi_checked:
                self._kpi_checked = True
                self.kpi = KpiRecorder() if all(f in truth for f in KpiRecorder.FIELDS) else None
            if self.kpi is not None:
                self.kpi.record(truth)
        self.n_rows += 1

    @property
    def rows(self) -> list[dict[str, Any]]:
        """All rows: the kept ones, or read back from the CSV file (values parsed back exactly)."""
        if self._kept is not None:
            return self._kept
        if self.path is None:
            raise RuntimeError("TruthRecorder(keep_rows=False) without a file keeps no rows")
        if self._file is not None:
            self._file.flush()
        with open(self.path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            return [dict(zip(header, map(_parse, cells))) for cells in reader]

    def close(self) -> None:
        """Flush and close the CSV file."""
        if self._file is not None:
            self._file.close()
            self._file = None


def warm_up(plant: Any) -> None:
    """Compile the plant's JIT kernel before the run loop, not while the peer waits: a plant that offers
    ``warm_up`` (the real one steps a throwaway twin) does it; a stand-in needs nothing."""
    warm = getattr(plant, "warm_up", None)
    if warm is not None:
        warm()


class PlantNode:
    """One plant on one bus handle; ``run_lockstep`` / ``run_realtime`` return a RunResult."""

    def __init__(
        self,
        io: NodeIO,
        plant: Any,
        *,
        recorder: TruthRecorder,
        bus_spec: str = "",
        out: Callable[[str], None] = print,
    ) -> None:
        self.io = io
        self.plant = plant
        self.recorder = recorder
        self.bus_spec = bus_spec
        self.out = out
        codec = io.codec
        self.tx_schedule = Schedule.from_specs(codec.tx)
        self.rx_schedule = Schedule.from_specs(codec.rx)
        self.supervisor = RxSupervisor(codec, start=0.0)
        self.events: list[NodeEvent] = []
        self._deenergised = False
        self._last_commands: Commands | None = None

    def _step_plant(self, k: int, t_s: float, commands: Commands, bus_time_s: float | None = None) -> None:
        self.recorder.record(k, t_s, self.plant.truth(), bus_time_s)
        self.plant.step(commands, dt=BASE_PERIOD_S)

    def _missing_ecu(self, mode: str, detail: str) -> str:
        if self.bus_spec.startswith("virtual"):
            hint = (
                "a virtual bus joins nodes of one process only: use --bus udp:PORT or vcan0 for two processes"
            )
        else:
            hint = f"start `ecu run --bus {self.bus_spec or '...'} --mode {mode}`"
        return f"plant-emulator: no ECU on {self.bus_spec or 'the bus'}{detail}; {hint}"

    def _summary(self, mode: str, k: int, wall_s: float, clock: CycleClock | None = None) -> list[str]:
        sim = k * BASE_PERIOD_S
        speed = f" ({sim / wall_s:.1f}x real time)" if wall_s > 0 else ""
        lines = [f"plant {mode}: {k} steps, {sim:.3f} s simulated in {wall_s:.2f} s wall{speed}"]
        if clock is not None:
            lines.append(lateness_line(clock.stats()))
        return lines + [traffic_table(self.supervisor, self.io.counts.sent)] + self.io.tx_lines()

    # -- lockstep -------------------------------------------------------------------------------
    def run_lockstep(
        self,
        n_steps: int,
        stop: threading.Event | None = None,
        timeout_s: float | None = None,
        retransmit_s: float = RETRANSMIT_S,
    ) -> RunResult:
        """Run ``n_steps`` steps as time master; stop on ``stop`` or an ECU silent for ``timeout_s``."""
        stop = stop or threading.Event()
        warm_up(self.plant)  # a JIT compilation now, not while the ECU waits for step 1
        inbox = StepInbox()
        k = 0
        self.io.sim_clock = lambda: k * BASE_PERIOD_S
        start = time.monotonic()
        answered = False
        code, reason = 0, "plant-emulator: stopped"
        while k < n_steps and not stop.is_set():
            sim_t = k * BASE_PERIOD_S
            signals = {
                **mapping.measurements_to_signals(self.plant.measurements()),
                **mapping.step_to_signals(k),
            }
            frames = [(self.io.send(name, signals[name]), name) for name in self.tx_schedule.due(k) + [STEP]]
            due_in = self.rx_schedule.due(k)
            acked = False
            sent_at = last_answer = time.monotonic()
            reported = False
            while not stop.is_set():
                result = self.io.recv(timeout=max(0.0, sent_at + retransmit_s - time.monotonic()))
                now = time.monotonic()
                if result is not None:
                    last_answer = now
                    decoded = self.supervisor.on_frame(result, sim_t)
                    if decoded is not None:
                        if decoded.name == STEP_ACK:
                            acked = (
                                acked
                                or int(decoded.signals[mapping.STEP_ACK_SIGNAL]) == k % mapping.STEP_MODULO
                            )
                        else:
                            inbox.offer(decoded)
                    if acked and inbox.has_all(due_in):
                        break
                    continue
                if now - sent_at < retransmit_s:
                    continue
                silent = now - last_answer
                if timeout_s is not None and silent >= timeout_s:
                    code = 2
                    reason = self._missing_ecu(
                        "lockstep",
                        f" within {timeout_s:g} s"
                        if not answered
                        else f" (silent for {timeout_s:g} s at step {k})",
                    )
                    break
                if not answered and not reported and silent >= WAIT_REPORT_S:
                    self.out(
                        f"plant-emulator: waiting for the ECU on {self.bus_spec or 'the bus'}: no "
                        f"HIL_StepAck after {silent:.0f} s (start `ecu run --bus {self.bus_spec or '...'} "
                        f"--mode lockstep`)"
                    )
                    reported = True
                for msg, name in frames:
                    self.io.send_message(msg, name, resend=True)
                sent_at = now
            if code or stop.is_set():
                break
            answered = True
            inbox.commit()
            self._step_plant(k, sim_t, mapping.signals_to_commands(self.supervisor.latest))
            k += 1
        if k == n_steps:
            self.recorder.record(k, k * BASE_PERIOD_S, self.plant.truth())
            reason = "plant-emulator: done"
        return RunResult(code, reason, self._summary("lockstep", k, time.monotonic() - start), k)

    # -- realtime -------------------------------------------------------------------------------
    def commands_now(self, now_s: float) -> Commands:
        """Latest valid ECU commands, or de-energised ones once a command message missed its deadline."""
        late = [n for n in self.supervisor.timed_out(now_s) if n in mapping.COMMAND_MESSAGES]
        if late:
            if not self._deenergised:
                self._deenergised = True
                self.events.append(
                    NodeEvent(
                        float(self.plant.t),
                        "ECU_TIMEOUT",
                        f"{', '.join(late)} missed the deadline: de-energised",
                    )
                )
            gear = self._last_commands.gear_request if self._last_commands else 0
            return Commands(
                solenoid_current=0.0, engine_torque_request=0.0, synchro_torque=0.0, gear_request=gear
            )
        if self._deenergised:
            self._deenergised = False
            self.events.append(NodeEvent(float(self.plant.t), "ECU_RECOVERED", "ECU commands valid again"))
        self._last_commands = mapping.signals_to_commands(self.supervisor.latest)
        return self._last_commands

    def run_realtime(
        self, n_steps: int, stop: threading.Event | None = None, timeout_s: float | None = None
    ) -> RunResult:
        """Publish at the DBC cycle times; step the plant once every ECU command message was seen."""
        stop = stop or threading.Event()
        self.io.sim_clock = None
        warm_up(self.plant)
        clock = CycleClock(BASE_PERIOD_S)
        clock.start()
        start = time.monotonic()
        last_rx = 0.0
        k = k0 = 0
        prev = -1
        started = reported = False
        code, reason = 0, "plant-emulator: stopped"
        while k < n_steps and not stop.is_set():
            clock.wait()
            now = time.monotonic() - start
            for result in self.io.drain():
                if self.supervisor.on_frame(result, now) is not None:
                    last_rx = now
            if timeout_s is not None and now - last_rx >= timeout_s:
                code = 2
                reason = self._missing_ecu(
                    "realtime",
                    f" within {timeout_s:g} s"
                    if not started
                    else f" (silent for {timeout_s:g} s at step {k})",
                )
                break
            if not started and self.supervisor.all_received(mapping.COMMAND_MESSAGES):
                started, k0 = True, clock.k  # simulated time starts with the first cycle the ECU is there
            signals = mapping.measurements_to_signals(self.plant.measurements())
            for name in self.tx_schedule.due_since(prev, clock.k):
                self.io.send(name, signals[name])
            prev = clock.k
            if not started:
                if not reported and now >= WAIT_REPORT_S:
                    self.out(
                        f"plant-emulator: waiting for the ECU on {self.bus_spec or 'the bus'} (start "
                        f"`ecu run --bus {self.bus_spec or '...'} --mode realtime`)"
                    )
                    reported = True
                continue
            commands = self.commands_now(now)
            # Physical time does not stop: after an overrun, catch up the skipped cycles (same commands).
            while k <= clock.k - k0 and k < n_steps:
                self._step_plant(k, float(self.plant.t), commands, bus_time_s=time.time())
                k += 1
        if k == n_steps:
            code, reason = 0, "plant-emulator: done"
            self.recorder.record(k, float(self.plant.t), self.plant.truth(), time.time())
        return RunResult(code, reason, self._summary("realtime", k, time.monotonic() - start, clock), k)


# -- report ------------------------------------------------------------------------------------------
def all_events(node: PlantNode) -> list[tuple[float, str, str]]:
    """The plant's physical events and the node's own events, by time: (t [s], kind, detail)."""
    out = [
        (
            float(e.t),
            e.kind,
            " ".join(f"{k}={_cell(v)}" for k, v in sorted(e.detail.items()))
            if isinstance(e.detail, dict)
            else str(e.detail),
        )
        for e in node.plant.events
    ]
    out += [(e.t, e.kind, e.detail) for e in node.events]
    return sorted(out, key=lambda e: e[0])


def shift_kpis(node: PlantNode) -> list[Any]:
    """Per-shift KPIs (paper Table I) from the true states after each step (fed to the recorder's
    ``kpi`` as they came) and the plant's events, exactly as the in-process runner records them."""
    from plant_emulator.kpi import shift_kpis as _shift_kpis

    rec = node.recorder.kpi
    return [] if rec is None else _shift_kpis(rec, node.plant.events)


def write_report(node: PlantNode, folder: Path | None) -> str:
    """Write events.csv and kpi.csv/kpi.txt into ``folder`` (truth.csv is streamed by the recorder);
    returns the printed KPI table."""
    from dataclasses import asdict

    from plant_emulator.kpi import format_table

    kpis = shift_kpis(node)
    table = format_table(kpis, "per-shift KPIs (plant's true states; paper Table I alongside)")
    if folder is None:
        return table
    with open(folder / "events.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t_s", "kind", "detail"])
        w.writerows([(repr(t), kind, detail) for t, kind, detail in all_events(node)])
    with open(folder / "kpi.csv", "w", newline="") as f:
        fields = list(asdict(kpis[0])) if kpis else ["name"]
        w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        w.writerows([{k: _cell(v) for k, v in asdict(r).items()} for r in kpis])
    (folder / "kpi.txt").write_text(table + "\n")
    return table
