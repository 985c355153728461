"""The plant emulator as a bus node: the step hook the node runtime drives, and the run's records.

:class:`PlantApp` is what the plant gives ``hilbus.runtime`` (realtime loop or lockstep master): each
cycle it applies the ECU's commands as its actuator drivers see them (``command_watchdog``: hold the
last valid command, de-energise after the command-loss time), integrates the elapsed base cycles,
records the true states, and returns the measurements to publish. :class:`TruthRecorder` streams the
true states to truth.csv; ``write_report`` writes the KPI table and the events after the run.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from enum import Enum
from pathlib import Path
from typing import Any

from hilbus.bus.supervision import RxSupervisor
from hilbus.contract import mapping
from hilbus.contract.messages import BASE_PERIOD_S, LOCKSTEP_MESSAGES
from hilbus.contract.protocols import PlantModel
from hilbus.contract.signals import Commands
from hilbus.runtime.app import Outputs
from hilbus.runtime.recorder import FLUSH_EVERY as FLUSH_EVERY  # truth.csv's flush interval, for the tests
from hilbus.runtime.recorder import StepRecorder, csv_cell, round_trip
from plant_emulator.command_watchdog import CommandWatchdog
from plant_emulator.kpi import ShiftKpi, ShiftKpiTracker, format_table, with_unreached
from plant_emulator.shift_kpi import KPI_UNITS
from plant_emulator.truth_columns import TRUTH_COLUMNS

KPI_TITLE = "per-shift KPIs (plant's true states; paper Table I alongside)"


_cell = csv_cell
truth_round_trip = round_trip  #: what truth.csv gives back for a value (floats to 12 significant digits)


class TruthRecorder(StepRecorder):
    """The plant's true states per step (truth.csv): step, t_s, [bus_time_s], the fields of ``Plant.truth()``
    (units and comments: ``plant_emulator.truth_columns``, for the MF4 copy).

    ``t_s`` is the simulated time. In lockstep it is also the bus time base: every frame in the log
    is stamped with the lockstep epoch plus its step's time. In realtime ``bus_time_s`` is the wall clock
    at the step, the time base of the log there.
    """

    what = "true-state file"
    declared = TRUTH_COLUMNS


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


#: event and KPI times [s] are written rounded to the µs (the decimal of round(t, 6)): the plant's events fall
#: on its sub-step grid (0.1 ms, plant.toml [integration]) from a time summed over the 1 ms steps, whose float
#: noise (4.500999999999838 for the 4.501 s step, ~1e-13 s) the rounding removes; 1 µs is 100 times finer
#: than the sub-step, so every time the model resolves keeps its digits
TIME_DECIMALS = 6


def clean_time(t: float) -> float:
    """``t`` [s] rounded to :data:`TIME_DECIMALS` decimals (its repr is then the short decimal)."""
    return round(t, TIME_DECIMALS)


def kpi_row(r: ShiftKpi) -> dict[str, Any]:
    """One KPI row for the files: its fields, then the strict engagement time and the status; the times [s]
    through :func:`clean_time`."""
    row = {**asdict(r), "dt_gear_in": r.dt_gear_in, "status": r.status}
    return {k: clean_time(v) if KPI_UNITS.get(k) == "s" and isinstance(v, float) else v for k, v in row.items()}


def kpi_json_rows(kpis: Sequence[ShiftKpi]) -> list[dict[str, Any]]:
    """The KPI rows for JSON: NaN as null, flags as 0/1, and ``complete``."""
    return [{k: _json_value(v) for k, v in kpi_row(r).items()} | {"complete": r.complete} for r in kpis]


def write_summary(node: PlantApp, folder: Path, run: dict[str, Any]) -> None:
    """run.json: how the run ended, its timing and protocol figures and the per-shift KPIs, for scripts
    (the benchmarks read it) next to the human-readable kpi.txt."""
    kpis = kpi_json_rows(shift_kpis(node))
    (folder / "run.json").write_text(json.dumps({**run, "plant_steps": node.steps, "kpis": kpis}, indent=1) + "\n")


def write_events(folder: Path, events: Sequence[tuple[float, str, str]]) -> None:
    """events.csv: t_s (to the µs, :func:`clean_time`), kind, detail."""
    with open(folder / "events.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t_s", "kind", "detail"])
        w.writerows([(repr(clean_time(t)), kind, detail) for t, kind, detail in events])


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
