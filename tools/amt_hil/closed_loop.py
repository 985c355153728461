"""ECU and plant closed in one process on the bench (:mod:`hilbus.bench`), no bus: the paper's Table I.

The wiring above both packages: it creates an ``ecu.Ecu`` and a ``plant_emulator.Plant``, steps them on a
:class:`hilbus.bench.Bench` and records, per cycle, the KPIs' true signals, the ECU's phase changes and
kiss-point observations. Prints, per shift, the paper's Table I next to ours (KPIs from the plant's true
states, plant_emulator.kpi).

    python -m amt_hil.closed_loop --scenario default --clutch new [--nominal-offset-mm 2] [--csv run.csv]
    python -m amt_hil.closed_loop --scenario launch_1_2 --out runs/quick   # run folder with its report

(``python tools/closed_loop.py`` runs the same.) Reusable core: ``run_closed_loop(...) -> ClosedLoopResult``
(``.kpis`` are the Table I rows).
"""

from __future__ import annotations

import argparse
import csv
import secrets
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amt_hil.report.cli import report_after_run
from ecu import CalibrationError, Ecu, load_calibration
from ecu.calibration import DEFAULT_PATH as CALIBRATION
from ecu.calibration import Calibration
from ecu.signal_columns import EcuSignalRecorder
from hilbus.bench import Bench, DbcLink, PauseProfile, PausingPlant, Step, cycles
from hilbus.bus.codec import DEFAULT_DBC, Codec, DbcError
from hilbus.bus.secoc import KEY_BYTES
from hilbus.cli.common import make_parser, positive
from hilbus.cli.runinfo import FileRef, RunInfo, write_runinfo
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.exit_codes import EXIT_FAILED, EXIT_USAGE
from hilbus.runtime.record_mf4 import mf4_missing
from plant_emulator import Plant, PlantEvent
from plant_emulator.kpi import (
    KpiRecorder,
    ShiftKpi,
    format_table,
    planned_shifts,
    rollback_radius,
    shift_kpis,
    unfinished,
    unfinished_line,
    with_unreached,
)
from plant_emulator.node import KPI_TITLE, TruthRecorder, event_rows, write_events, write_kpi_files
from plant_emulator.param_overrides import add_set_option, parse_set
from plant_emulator.scenario import load_scenario, scenarios_dir
from plant_emulator.sensors import SensorSpec, add_sensors_option

PAUSED_RUN_LIMIT = 10  #: a paused plant's run ends after at most this many times its cycles of wall (bench) time


@dataclass
class ClosedLoopResult:
    kpis: list[ShiftKpi]
    events: list[PlantEvent]
    phases: list[tuple[float, int]]  #: (t, phase) at every phase change, in order
    kiss: list[tuple[float, float, float]]  #: (t, estimate, raw observation) at every kiss observation
    true_kiss: float  #: m, the plant's kiss point
    faults: int  #: OR of all ECU fault bits seen
    trace: list[dict[str, Any]] = field(default_factory=list)
    write_errors: list[str] = field(default_factory=list)  #: refused writes of truth.csv / ecu.csv (disk full)


class EcuRecorder:
    """A bench observer: the KPIs' true signals after each step, the ECU's phase changes and kiss
    observations (at t_k), the OR of its fault bits, with ``trace`` one row per cycle for the CSV, and with
    ``out`` the run folder's truth.csv (the plant after each step, as the plant node writes it) and ecu.csv
    (the ECU's signals of cycle k at t_k), streamed; with ``mf4`` also truth.mf4 and ecu.mf4 from them.
    ``stepped``: whether the bench cycle just run stepped the plant (a paused plant's state repeats; the KPIs
    and truth.csv take it once)."""

    def __init__(
        self,
        trace: bool = False,
        out: Path | None = None,
        mf4: bool = False,
        stepped: Callable[[], bool] | None = None,
    ) -> None:
        self.stepped = stepped
        self.truth_csv: TruthRecorder | None = None
        self.ecu_csv: EcuSignalRecorder | None = None
        if out is not None:
            self.truth_csv = TruthRecorder(out / "truth.csv", realtime=False, mf4=out / "truth.mf4" if mf4 else None)
            self.ecu_csv = EcuSignalRecorder(out / "ecu.csv", realtime=False, mf4=out / "ecu.mf4" if mf4 else None)
        self.kpi = KpiRecorder()
        self.phases: list[tuple[float, int]] = []
        self.kiss: list[tuple[float, float, float]] = []
        self.rows: list[dict[str, Any]] = []
        self.faults = 0
        self.trace = trace
        self._phase, self._observations = -1, 0

    def __call__(self, step: Step) -> None:
        truth = step.truth()
        new = self.stepped is None or self.stepped()
        if new:
            self.kpi.record(truth)
        self.faults |= int(step.status.faults)
        if int(step.status.phase) != self._phase:
            self._phase = int(step.status.phase)
            self.phases.append((step.t, self._phase))
        sig = step.signals()
        if self.truth_csv is not None and self.ecu_csv is not None:
            if new:
                self.truth_csv.record(step.k + 1, (step.k + 1) * BASE_PERIOD_S, truth)
            self.ecu_csv.record(step.k, step.k * BASE_PERIOD_S, sig)
        if sig["kiss_observations"] != self._observations:
            self._observations = sig["kiss_observations"]
            self.kiss.append((step.t, sig["kiss_estimate"], sig["kiss_last_observation"]))
        if self.trace:
            cmd = step.commands
            row = {f"true_{k}": v for k, v in truth.items()}
            row.update({f"ecu_{k}": v for k, v in sig.items()})
            row.update(
                cmd_current=cmd.solenoid_current,
                cmd_engine_torque=cmd.engine_torque_request,
                cmd_synchro_torque=cmd.synchro_torque,
                cmd_gear=cmd.gear_request,
            )
            self.rows.append(row)


def _calibration(
    calibration: Calibration | str | Path | None, nominal_offset_mm: float, kiss_initial_mm: float | None
) -> Calibration:
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    if nominal_offset_mm:
        cal = cal.with_nominal_offset(nominal_offset_mm * 1e-3)
    if kiss_initial_mm is not None:
        cal = cal.with_kiss_initial(kiss_initial_mm * 1e-3)
    return cal


def run_closed_loop(
    scenario: str = "default",
    clutch: str = "new",
    nominal_offset_mm: float = 0.0,
    duration: float | None = None,
    calibration: Calibration | str | Path | None = None,
    kiss_initial_mm: float | None = None,
    trace: bool = False,
    dbc_effects: bool = False,
    overrides: dict[str, Any] | None = None,
    sensors: str | SensorSpec | None = None,
    out: Path | None = None,
    mf4: bool = False,
    pauses: PauseProfile | None = None,
) -> ClosedLoopResult:
    """Run one scenario closed loop (``duration`` seconds, default the scenario's); returns the KPI rows and
    what the ECU did. ``dbc_effects``: the exchanged values quantised and held as the bus contract does
    (:class:`hilbus.bench.DbcLink`), else handed over exactly. Bad input (scenario, clutch wear,
    calibration, a plant ``overrides`` entry ``"section.field": value``, a ``sensors`` set name or file) raises
    ValueError or CalibrationError. ``out``: stream truth.csv and ecu.csv into this (existing) folder (``mf4``:
    and their MF4 copies at the end). ``pauses``: the plant starved of CPU (:class:`hilbus.bench.PausingPlant`:
    it pauses, the ECU runs on)."""
    ecu = Ecu.create(_calibration(calibration, nominal_offset_mm, kiss_initial_mm))
    plant = Plant.create(clutch=clutch, scenario=scenario, overrides=overrides, sensors=sensors)
    starved = PausingPlant(plant, pauses) if pauses is not None else None
    rec = EcuRecorder(trace, out, mf4, None if starved is None else lambda: starved.stepped)
    # the in-process loop sends no frame (the link only quantises and holds): a throwaway SecOC key
    link = DbcLink(Codec("PLANT", key=secrets.token_bytes(KEY_BYTES))) if dbc_effects else None
    bench = Bench(starved or plant, ecu, link=link, inputs=starved, observers=[rec])
    if rec.truth_csv is not None:
        rec.truth_csv.record(0, 0.0, plant.truth())  # row 0: the initial state, as the plant node writes it
    try:
        n = cycles(duration if duration is not None else plant.scenario.duration_s)
        if starved is None:
            bench.run(n)
        else:  # the scenario's time is the plant's: run on until the paused car has lived it
            bench.run(PAUSED_RUN_LIMIT * n, until=lambda _: starved.steps >= n)
    finally:
        for f in (rec.truth_csv, rec.ecu_csv):
            if f is not None:
                f.close()
    true_kiss = float(plant.params.clutch.curve(clutch).x_kiss_m)
    return ClosedLoopResult(
        with_unreached(
            shift_kpis(rec.kpi, plant.events, wheel_radius_m=rollback_radius(plant.params, plant.scenario)),
            planned_shifts(plant.scenario),
        ),
        list(plant.events),
        rec.phases,
        rec.kiss,
        true_kiss,
        rec.faults,
        rec.rows,
        [f.error for f in (rec.truth_csv, rec.ecu_csv) if f is not None and f.error is not None],
    )


def write_csv(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """True states and ECU signals on one time base (plant time after the step)."""
    if not rows:
        return
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


def write_run_folder(out: Path, res: ClosedLoopResult, args: argparse.Namespace, duration_s: float) -> None:
    """The run folder beside truth.csv and ecu.csv: events.csv, kpi.csv/kpi.json/kpi.txt, runinfo.json."""
    write_events(out, event_rows(res.events))
    write_kpi_files(out, res.kpis, format_table(res.kpis, KPI_TITLE))
    scenario = Path(args.scenario) if Path(args.scenario).suffix else scenarios_dir() / f"{args.scenario}.toml"
    write_runinfo(
        out,
        RunInfo(
            node="closed_loop",
            mode="in-process",
            bus="none (in-process" + (", DBC quantisation and hold)" if args.dbc_effects else ")"),
            dbc=FileRef.of(str(DEFAULT_DBC)),
            scenario=FileRef.of(args.scenario, scenario),
            calibration=FileRef.of(args.calibration or "packaged", args.calibration or CALIBRATION),
            clutch=args.clutch,
            extra={
                "duration_s": duration_s,
                "nominal_offset_mm": args.nominal_offset_mm,
                "kiss_initial_mm": args.kiss_initial_mm,
                "plant_overrides": parse_set(args.overrides),
                "sensors": args.sensors,
                "clutch_kiss_m": res.true_kiss,
                "time_base": "truth.csv row k: the plant at t_s = k ms; ecu.csv row k: the ECU's cycle on t_k",
            },
        ),
    )


def _parser() -> argparse.ArgumentParser:
    ap = make_parser("closed_loop", "ECU + plant closed loop in one process at 1 ms (Table I KPIs)")
    ap.add_argument("--scenario", default="default", help="scenario name or TOML path (default: default)")
    ap.add_argument("--clutch", default="new", help="clutch wear: new, medium, high (default: new)")
    ap.add_argument(
        "--nominal-offset-mm",
        type=float,
        default=0.0,
        help="shift the ECU's nominal clutch characteristic by this many mm (deliberately wrong)",
    )
    ap.add_argument("--kiss-initial-mm", type=float, default=None, help="initial kiss-point estimate (mm)")
    ap.add_argument("--duration", type=positive, default=None, help="seconds to run (default: the scenario's)")
    ap.add_argument("--calibration", default=None, help="ECU calibration TOML (default: the packaged one)")
    add_set_option(ap)
    add_sensors_option(ap)
    ap.add_argument("--csv", default=None, help="write true states + ECU signals to this CSV file")
    ap.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="run folder: truth.csv, ecu.csv, events.csv, kpi.csv/kpi.json/kpi.txt, runinfo.json and the report",
    )
    ap.add_argument("--no-report", action="store_true", help="with --out: skip the figures and report.md")
    ap.add_argument(
        "--mf4",
        action="store_true",
        help="with --out: also truth.mf4 and ecu.mf4 (ASAM MDF 4, SI units and comments; needs the mf4 extra)",
    )
    ap.add_argument(
        "--dbc-effects",
        action="store_true",
        help="quantise and hold the exchanged values as dbc/amt.dbc does (what a bus run sees)",
    )
    return ap


def _print_result(res: ClosedLoopResult, args: argparse.Namespace) -> None:
    title = f"scenario={args.scenario} clutch={args.clutch} nominal_offset={args.nominal_offset_mm:g} mm"
    if args.overrides:
        title += " set " + " ".join(args.overrides)
    if args.sensors:
        title += f" sensors {args.sensors}"
    title += " (DBC quantisation and hold)" if args.dbc_effects else ""
    print(format_table(res.kpis, title))
    kiss = ", ".join(f"{e * 1e3:.2f}" for _, e, _ in res.kiss)
    print(f"kiss point: true {res.true_kiss * 1e3:.2f} mm, ECU estimate after each engagement [mm]: {kiss}")
    stalls = sum(1 for e in res.events if e.kind == "STALL")
    print(f"stalls: {stalls}, ECU fault bits seen: {res.faults:#x}")


def main(argv: list[str] | None = None) -> int:
    """``python -m amt_hil.closed_loop``: run, print the table; bad input is one line on stderr, exit 2."""
    args = _parser().parse_args(argv)
    out = Path(args.out) if args.out else None
    why = ("--mf4 writes into the run folder: give --out DIR" if out is None else mf4_missing()) if args.mf4 else None
    if why is not None:
        print(f"closed_loop: {why}", file=sys.stderr)
        return EXIT_USAGE
    if out is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"closed_loop: cannot create run folder {out}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_USAGE
    try:
        res = run_closed_loop(
            args.scenario,
            args.clutch,
            args.nominal_offset_mm,
            args.duration,
            args.calibration,
            args.kiss_initial_mm,
            trace=args.csv is not None,
            dbc_effects=args.dbc_effects,
            overrides=parse_set(args.overrides),
            sensors=args.sensors,
            out=out,
            mf4=args.mf4,
        )
    except (CalibrationError, DbcError, ValueError) as exc:
        print(f"closed_loop: {exc}", file=sys.stderr)
        return EXIT_USAGE
    _print_result(res, args)
    if args.csv:
        try:
            write_csv(args.csv, res.trace)
        except OSError as exc:
            print(f"closed_loop: cannot write {args.csv}: {exc.strerror}", file=sys.stderr)
            return EXIT_USAGE
        print(f"trace written to {args.csv}")
    scenario_s = load_scenario(args.scenario).duration_s
    if out is not None:
        try:
            write_run_folder(out, res, args, args.duration if args.duration is not None else scenario_s)
        except OSError as exc:
            res.write_errors.append(f"cannot write the run folder {out}: {exc.strerror or exc}")
        if res.write_errors:  # the table is printed; the run folder is incomplete: no report on it
            print(f"closed_loop: {res.write_errors[0]}", file=sys.stderr)
            return 2
        report = None if args.no_report else report_after_run(out, "closed_loop")
        print(f"run folder {out}" + (f", report {report}" if report else ""))
    whole = args.duration is None or args.duration >= scenario_s
    bad = unfinished(res.kpis) if whole else []
    if bad:
        print(
            f"closed_loop: {len(bad)} of {len(res.kpis)} shifts did not complete: {unfinished_line(bad)}",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
