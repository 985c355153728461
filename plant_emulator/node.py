"""The plant emulator as a bus node: the step hook the node runtime drives, and the run's records.

:class:`PlantApp` is what the plant gives ``hilbus.runtime`` (realtime loop or lockstep master): each
cycle it applies the ECU's commands as its actuator drivers see them (``command_watchdog``: hold the
last valid command, de-energise after the command-loss time), integrates the elapsed base cycles,
records the true states, and returns the measurements to publish. :class:`TruthRecorder` streams the
true states to truth.csv; ``write_report`` writes the KPI table and the events after the run.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from enum import Enum
from pathlib import Path
from typing import IO, Any

from hilbus.bus.log import WriteGuard
from hilbus.bus.supervision import RxSupervisor
from hilbus.contract import mapping
from hilbus.contract.messages import BASE_PERIOD_S, LOCKSTEP_MESSAGES
from hilbus.contract.protocols import PlantModel
from hilbus.contract.signals import Commands
from hilbus.runtime.app import Outputs
from plant_emulator.command_watchdog import CommandWatchdog
from plant_emulator.kpi import ShiftKpi, ShiftKpiTracker, format_table, with_unreached
from plant_emulator.shift_kpi import KPI_UNITS

KPI_TITLE = "per-shift KPIs (plant's true states; paper Table I alongside)"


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


def _plain(s: str) -> str:
    """A string cell that needs no CSV quoting (else KeyError: the row goes through csv.writer)."""
    if "," in s or '"' in s or "\n" in s or "\r" in s:
        raise KeyError(s)
    return s


#: cell text by exact type, the same as ``_cell`` gives through csv.writer (floats by repr: exact)
_FAST: dict[type, Any] = {float: float.__repr__, int: int.__repr__, bool: lambda b: "1" if b else "0", str: _plain}


#: truth.csv floats: 12 significant digits (``%.12g``), 7 orders of magnitude finer than the finest DBC
#: resolution relative to its range (0.125 rpm in 8000 rpm: 1.6e-5) and coarser than the float noise of
#: a time summed over ms steps (2.113999999999878 is written 2.114); every backend writes the same digits,
#: so truth files still compare byte for byte between backends. Integral floats lose their ".0" (150).
TRUTH_DIGITS = 12
_TRUTH_FLOAT = f"%.{TRUTH_DIGITS}g".__mod__
_TRUTH_FAST: dict[type, Any] = {**_FAST, float: _TRUTH_FLOAT}
BUS_TIME_FORMAT = "%.6f"  #: truth.csv bus_time_s (realtime wall time): to the µs, as candump -L stamps


def _truth_cell(value: Any) -> Any:
    """A truth.csv cell: floats to :data:`TRUTH_DIGITS` significant digits, the rest as ``_cell``."""
    return _TRUTH_FLOAT(value) if isinstance(value, float) else _cell(value)


def truth_round_trip(value: Any) -> Any:
    """What truth.csv gives back for ``value`` (floats to TRUTH_DIGITS significant digits)."""
    return _parse(str(_truth_cell(value)))


def _parse(cell: str) -> Any:
    """A truth.csv cell back to its value: int, float (to the digits written) or string."""
    for kind in (int, float):
        try:
            return kind(cell)
        except ValueError:
            pass
    return cell


class TruthRecorder(WriteGuard):
    """The plant's true states per step, streamed to CSV: step, t_s, [bus_time_s], truth fields.

    ``t_s`` is the simulated time. In lockstep it is also the bus time base: every frame in the log
    is stamped with its step's time. In realtime ``bus_time_s`` is the wall clock at the step, the
    time base of the log there.

    Rows go to the file as they come (flushed every ``flush_every`` rows) and nothing is kept per step;
    ``keep_rows`` (default: only when there is no file) keeps the rows in memory, for tests; with a file,
    ``rows`` reads it back.
    """

    def __init__(
        self,
        path: str | Path | None,
        realtime: bool,
        *,
        keep_rows: bool | None = None,
        flush_every: int = FLUSH_EVERY,
    ) -> None:
        self.realtime = realtime
        self.path = Path(path) if path is not None else None
        # the recorder owns the file for the whole run (rows stream in); close() closes it
        self._file: IO[str] | None = open(path, "w", newline="") if path is not None else None  # noqa: SIM115
        self._writer: Any = None
        keep = path is None if keep_rows is None else keep_rows
        self._kept: list[dict[str, Any]] | None = [] if keep else None
        self.flush_every = max(1, flush_every)
        self.n_rows = 0

    def record(self, step: int, t_s: float, truth: Mapping[str, Any], bus_time_s: float | None = None) -> None:
        """Add one row: write it, keep it only if asked to. ``t_s`` should be step·dt (the file gets it to
        TRUTH_DIGITS significant digits, so step·1e-3 is written as its decimal)."""
        if self._kept is not None:
            head = (step, t_s, bus_time_s) if self.realtime else (step, t_s)
            self._kept.append({**dict(zip(self._head_names, head, strict=True)), **truth})
        if self._file is not None:
            try:
                self._write(step, t_s, bus_time_s, truth)
            except OSError as exc:  # disk full, ...: what reached the file stays, the run is asked to stop
                self.failed(f"true-state file {self.path}", exc)
                self._drop_file()
        self.n_rows += 1

    def _write(self, step: int, t_s: float, bus_time_s: float | None, truth: Mapping[str, Any]) -> None:
        file = self._file
        assert file is not None
        if self._writer is None:
            self._writer = csv.writer(file, lineterminator="\n")
            self._writer.writerow([*self._head_names, *truth])
        cells = [str(step), _TRUTH_FLOAT(t_s)]
        if self.realtime:
            cells.append("" if bus_time_s is None else BUS_TIME_FORMAT % bus_time_s)
        try:  # the common case without csv quoting: ~2x faster than csv.writer over _truth_cell
            file.write(",".join(cells + [_TRUTH_FAST[type(v)](v) for v in truth.values()]) + "\n")
        except KeyError:
            self._writer.writerow(cells + [_truth_cell(v) for v in truth.values()])
        if (self.n_rows + 1) % self.flush_every == 0:
            file.flush()

    def _drop_file(self) -> None:
        """Close the file after a refused write (its unwritten buffer is lost; the descriptor is released)."""
        file, self._file = self._file, None
        if file is not None:
            with contextlib.suppress(OSError):
                file.close()

    @property
    def _head_names(self) -> tuple[str, ...]:
        return ("step", "t_s", "bus_time_s") if self.realtime else ("step", "t_s")

    @property
    def rows(self) -> list[dict[str, Any]]:
        """All rows: the kept ones, or read back from the CSV file (floats to the digits written)."""
        if self._kept is not None:
            return self._kept
        if self.path is None:
            raise RuntimeError("TruthRecorder(keep_rows=False) without a file keeps no rows")
        if self._file is not None:
            self._file.flush()
        with open(self.path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            return [dict(zip(header, map(_parse, cells), strict=False)) for cells in reader]

    def close(self) -> None:
        """Flush and close the CSV file (a refused final flush is recorded in ``error``)."""
        if self._file is not None:
            try:
                self._file.flush()
            except OSError as exc:
                self.failed(f"true-state file {self.path}", exc)
            self._drop_file()


def warm_up(plant: Any) -> None:
    """Compile the plant's JIT kernel before the run loop, not while the peer waits: a plant that offers
    ``warm_up`` (the real one steps a throwaway twin) does it; a stand-in needs nothing."""
    warm = getattr(plant, "warm_up", None)
    if warm is not None:
        warm()


class PlantApp:
    """The plant as a node of the runtime: ``n_steps`` base cycles of physics, then done."""

    name = "plant-emulator"
    start_messages = mapping.COMMAND_MESSAGES

    def __init__(
        self,
        plant: PlantModel,
        recorder: TruthRecorder,
        n_steps: int,
        *,
        command_loss_s: float,
        bus_spec: str = "",
        realtime: bool = False,
        catch_up: bool = False,
        planned: list[tuple[str, int]] | None = None,
        wheel_radius_m: float | None = None,
    ) -> None:
        self.plant = plant
        #: the shifts the scenario plans (``kpi.planned_shifts``): a row each, "not reached" if never requested
        self.planned = planned or []
        self.recorder = recorder
        self.n_steps = n_steps
        self.watchdog = CommandWatchdog(command_loss_s)
        self.bus_spec = bus_spec
        self.realtime = realtime
        self.catch_up = catch_up
        self.skipped = 0  #: realtime without catch-up: base cycles the plant's own overruns left out
        self.steps = 0
        self._done = False
        self.last_commands: Commands | None = None
        #: the receive supervision the runtime drives this node with (its E2E events go into events.csv)
        self.rx: RxSupervisor | None = None
        #: Table I KPIs online from the true state after each step (None for a stand-in without those signals)
        self.kpi: ShiftKpiTracker | None = None
        self._events_seen = 0
        self._rows: list[tuple[int, Mapping[str, Any], float | None]] = []  #: truth rows not yet written
        self._kpi_feed: list[tuple[Sequence[Any], Mapping[str, Any]]] = []  #: (events, state after) not yet fed
        warm_up(plant)
        #: the state the next step starts from (row `steps` of truth.csv); None until taken after a step
        first = plant.truth()
        self._truth: Mapping[str, Any] | None = first
        if all(f in first for f in ShiftKpiTracker.FIELDS):
            self.kpi = ShiftKpiTracker(wheel_radius_m=wheel_radius_m)  # kpi.rollback_radius (None: rows NaN)

    @property
    def done(self) -> bool:
        return self._done

    def peer_hint(self, mode: str) -> str:
        if self.bus_spec.startswith("virtual"):
            return "a virtual bus joins nodes of one process only: use --bus udp:PORT or vcan0 for two processes"
        return f"start `ecu run --bus {self.bus_spec or '...'} --mode {mode}`"

    def _publish(self) -> Outputs:
        return mapping.measurements_to_signals(self.plant.measurements())

    def idle(self, t_s: float, rx: RxSupervisor) -> Outputs:
        """Before the ECU is there: publish the initial state, do not step."""
        self.rx = rx
        return self._publish()

    def cycle(self, k: int, t_s: float, rx: RxSupervisor, elapsed: int) -> Outputs:
        """Apply the commands (as the drivers see them at ``t_s``) and advance the physics.

        After an overrun of its own (``elapsed`` > 1) the plant either catches the missed cycles up with the
        same commands (``catch_up``: simulated time stays with the wall clock, but the actuators run open
        loop for the whole stall, which no ECU could have answered), or it advances one cycle and lets
        simulated time fall behind (the default: the stall is a pause of the car, which the ECU sees as
        late inputs and holds through). The skipped cycles are counted."""
        self.rx = rx
        if elapsed == 0:  # the first cycle only publishes the initial state
            return self._publish()
        commands = self.watchdog.commands(t_s, rx, float(self.plant.t))
        self.last_commands = commands
        if elapsed > 1 and not self.catch_up:
            self.skipped += elapsed - 1
            elapsed = 1
        bus_time = time.time() if self.realtime else None
        for _ in range(elapsed):
            if self.steps >= self.n_steps:
                break
            # the state this step starts from (taken here when catching up, else by after_send)
            self._rows.append((self.steps, self._after_step(), bus_time))
            self.plant.step(commands, dt=BASE_PERIOD_S)
            self.steps += 1
            self._truth = None
        if self.steps >= self.n_steps and not self._done:
            self._rows.append((self.steps, self._after_step(), bus_time))
            self._done = True
        return self._publish()

    def _after_step(self) -> Mapping[str, Any]:
        """The true state after the last step (taken once, with its KPI sample and that step's events)."""
        truth = self._truth
        if truth is None:
            truth = self.plant.truth()
            self._truth = truth
            if self.kpi is not None:
                events = self.plant.events
                self._kpi_feed.append((events[self._events_seen :], truth))
                self._events_seen = len(events)
        return truth

    def after_send(self) -> None:
        """The bookkeeping of the cycles just run (the true state, truth.csv rows, KPI tracker), done once
        their frames are sent: in lockstep this runs while the ECU computes, off the critical path."""
        self._after_step()
        record = self.recorder.record
        for step, truth, bus_time in self._rows:
            record(step, step * BASE_PERIOD_S, truth, bus_time)
        self._rows.clear()
        if self.kpi is not None:
            for events, truth in self._kpi_feed:
                self.kpi.on_events(events)
                self.kpi.on_sample(truth)
        self._kpi_feed.clear()


# -- report ------------------------------------------------------------------------------------------
def event_rows(events: Sequence[Any]) -> list[tuple[float, str, str]]:
    """Plant events (``.t``, ``.kind``, ``.detail``) as events.csv rows: (t [s], kind, detail as k=v ...)."""
    return [
        (
            float(e.t),
            e.kind,
            " ".join(f"{k}={_cell(v)}" for k, v in sorted(e.detail.items()))
            if isinstance(e.detail, dict)
            else str(e.detail),
        )
        for e in events
    ]


def all_events(node: PlantApp) -> list[tuple[float, str, str]]:
    """The plant's physical events and the node's own events, by time: (t [s], kind, detail)."""
    out = event_rows(node.plant.events) + [(e.t, e.kind, e.detail) for e in node.watchdog.events]
    if node.rx is not None:  # E2E_INVALID/_VALID/_FOREIGN, CONTRACT_MISMATCH, CROSS_TALK, on the receive clock
        out += node.rx.events
    return sorted(out, key=lambda e: e[0])


def e2e_summary(rx: RxSupervisor) -> dict[str, Any]:
    """The plant's E2E supervision at the end of the run, for run.json: per received message how often it
    went INVALID, the frames refused meanwhile and its last state; foreign frames on the plant's own ids."""
    return {
        "messages": {
            name: {
                "state": rx.e2e[name].state.value,
                "invalid": c.invalid,
                "refused_while_invalid": c.rejected["e2e_invalid"],
                "counter_repeat": c.rejected["counter_repeat"],
                "counter_jump": c.rejected["counter_jump"],
                "crc": c.rejected["crc"],
                "mac": c.rejected["mac"],  # SecOC: failed the MAC (no key: a forgery)
                "replay": c.rejected["replay"],  # SecOC: an authenticated frame accepted before
            }
            for name, c in rx.counts.items()
            if name not in LOCKSTEP_MESSAGES  # markers are checked by the lockstep protocol, not E2E-supervised
        },
        "foreign": dict(rx.foreign),
        "contract_mismatch": rx.contract_mismatch,
        "cross_talk": rx.cross_talk,
    }


def shift_kpis(node: PlantApp) -> list[ShiftKpi]:
    """Per-shift KPIs (paper Table I) from the true states after each step and the plant's events, fed to
    the node's tracker as they came (the same rows as the in-process runner's)."""
    node.after_send()
    rows = [] if node.kpi is None else node.kpi.finish()
    return with_unreached(rows, node.planned)


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return _cell(v) if isinstance(v, (bool, Enum)) else v


def ecu_seen(rx: RxSupervisor) -> dict[str, Any]:
    """What the ECU last reported in ECU_Status, as the plant received it (None before any status)."""
    if rx.last_rx.get(mapping.STATUS) is None:
        return {"status_received": False}
    st = mapping.signals_to_status(rx.latest)
    return {
        "status_received": True,
        "phase": st.phase.name,
        "fault_episodes": st.fault_episodes,
        "faults": int(st.faults),
    }


def kpi_row(r: ShiftKpi) -> dict[str, Any]:
    """One KPI row for the files: its fields, then the strict engagement time and the status."""
    return {**asdict(r), "dt_gear_in": r.dt_gear_in, "status": r.status}


def kpi_json_rows(kpis: Sequence[ShiftKpi]) -> list[dict[str, Any]]:
    """The KPI rows for JSON: NaN as null, flags as 0/1, and ``complete``."""
    return [{k: _json_value(v) for k, v in kpi_row(r).items()} | {"complete": r.complete} for r in kpis]


def write_summary(node: PlantApp, folder: Path, run: dict[str, Any]) -> None:
    """run.json: how the run ended, its timing and protocol figures and the per-shift KPIs, for scripts
    (the benchmarks read it) next to the human-readable kpi.txt."""
    kpis = kpi_json_rows(shift_kpis(node))
    (folder / "run.json").write_text(json.dumps({**run, "plant_steps": node.steps, "kpis": kpis}, indent=1) + "\n")


def write_events(folder: Path, events: Sequence[tuple[float, str, str]]) -> None:
    """events.csv: t_s (exact, by repr), kind, detail."""
    with open(folder / "events.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t_s", "kind", "detail"])
        w.writerows([(repr(t), kind, detail) for t, kind, detail in events])


def write_kpi_files(folder: Path, kpis: Sequence[ShiftKpi], table: str) -> None:
    """kpi.csv (one row per shift, SI units), kpi.json (the same rows with ``units``, for scripts and the
    report) and kpi.txt (the printed ``table``)."""
    with open(folder / "kpi.csv", "w", newline="") as f:
        fields = list(kpi_row(kpis[0])) if kpis else ["name"]
        dw = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
        dw.writeheader()
        dw.writerows([{k: _cell(v) for k, v in kpi_row(r).items()} for r in kpis])
    (folder / "kpi.json").write_text(json.dumps({"units": KPI_UNITS, "shifts": kpi_json_rows(kpis)}, indent=1) + "\n")
    (folder / "kpi.txt").write_text(table + "\n")


def write_report(node: PlantApp, folder: Path | None) -> str:
    """Write events.csv and kpi.csv/kpi.json/kpi.txt into ``folder`` (truth.csv is streamed by the recorder);
    returns the printed KPI table."""
    kpis = shift_kpis(node)
    table = format_table(kpis, KPI_TITLE)
    if folder is not None:
        write_events(folder, all_events(node))
        write_kpi_files(folder, kpis, table)
    return table
