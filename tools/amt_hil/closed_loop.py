"""ECU and plant closed in one process on the bench (:mod:`hilbus.bench`), no bus: the paper's Table I.

The wiring above both packages: it creates an ``ecu.Ecu`` and a ``plant_emulator.Plant``, steps them on a
:class:`hilbus.bench.Bench` and records, per cycle, the KPIs' true signals, the ECU's phase changes and
kiss-point observations. Prints, per shift, the paper's Table I next to ours (KPIs from the plant's true
states, plant_emulator.kpi).

    python -m amt_hil.closed_loop --scenario default --clutch new [--nominal-offset-mm 2] [--csv run.csv]

(``python tools/closed_loop.py`` runs the same.) Reusable core: ``run_closed_loop(...) -> ClosedLoopResult``
(``.kpis`` are the Table I rows).
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ecu import CalibrationError, Ecu, load_calibration
from ecu.calibration import Calibration
from hilbus.bench import Bench, DbcLink, Step, cycles
from hilbus.bus.codec import Codec, DbcError
from hilbus.cli.common import make_parser, positive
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
from plant_emulator.param_overrides import add_set_option, parse_set
from plant_emulator.scenario import load_scenario
from plant_emulator.sensors import add_sensors_option


@dataclass
class ClosedLoopResult:
    kpis: list[ShiftKpi]
    events: list[PlantEvent]
    phases: list[tuple[float, int]]  #: (t, phase) at every phase change, in order
    kiss: list[tuple[float, float, float]]  #: (t, estimate, raw observation) at every kiss observation
    true_kiss: float  #: m, the plant's kiss point
    faults: int  #: OR of all ECU fault bits seen
    trace: list[dict[str, Any]] = field(default_factory=list)


class EcuRecorder:
    """A bench observer: the KPIs' true signals after each step, the ECU's phase changes and kiss
    observations (at t_k), the OR of its fault bits, and with ``trace`` one row per cycle for the CSV."""

    def __init__(self, trace: bool = False) -> None:
        self.kpi = KpiRecorder()
        self.phases: list[tuple[float, int]] = []
        self.kiss: list[tuple[float, float, float]] = []
        self.rows: list[dict[str, Any]] = []
        self.faults = 0
        self.trace = trace
        self._phase, self._observations = -1, 0

    def __call__(self, step: Step) -> None:
        truth = step.truth()
        self.kpi.record(truth)
        self.faults |= int(step.status.faults)
        if int(step.status.phase) != self._phase:
            self._phase = int(step.status.phase)
            self.phases.append((step.t, self._phase))
        sig = step.signals()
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
    sensors: str | None = None,
) -> ClosedLoopResult:
    """Run one scenario closed loop (``duration`` seconds, default the scenario's); returns the KPI rows and
    what the ECU did. ``dbc_effects``: the exchanged values quantised and held as the bus contract does
    (:class:`hilbus.bench.DbcLink`), else handed over exactly. Bad input (scenario, clutch wear,
    calibration, a plant ``overrides`` entry ``"section.field": value``, a ``sensors`` set name or file) raises
    ValueError or CalibrationError."""
    ecu = Ecu.create(_calibration(calibration, nominal_offset_mm, kiss_initial_mm))
    plant = Plant.create(clutch=clutch, scenario=scenario, overrides=overrides, sensors=sensors)
    rec = EcuRecorder(trace)
    link = DbcLink(Codec("PLANT")) if dbc_effects else None
    bench = Bench(plant, ecu, link=link, observers=[rec])
    bench.run(cycles(duration if duration is not None else plant.scenario.duration_s))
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
    )


def write_csv(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """True states and ECU signals on one time base (plant time after the step)."""
    if not rows:
        return
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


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
        )
    except (CalibrationError, DbcError, ValueError) as exc:
        print(f"closed_loop: {exc}", file=sys.stderr)
        return 2
    _print_result(res, args)
    if args.csv:
        try:
            write_csv(args.csv, res.trace)
        except OSError as exc:
            print(f"closed_loop: cannot write {args.csv}: {exc.strerror}", file=sys.stderr)
            return 2
        print(f"trace written to {args.csv}")
    whole = args.duration is None or args.duration >= load_scenario(args.scenario).duration_s
    bad = unfinished(res.kpis) if whole else []
    if bad:
        print(
            f"closed_loop: {len(bad)} of {len(res.kpis)} shifts did not complete: {unfinished_line(bad)}",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
