"""In-process closed loop: the ECU and the plant stepped together at 1 ms, no bus (the bench).

Step ordering (docs/design.md): at cycle k the plant publishes Measurements for t_k, the ECU computes
Commands from them, the plant applies them over [t_k, t_k+1). Prints, per shift, the paper's Table I
next to ours (KPIs from the plant's true states, plant_emulator.kpi).

    python tools/closed_loop.py --scenario default --clutch new [--nominal-offset-mm 2] [--csv run.csv]

Reusable core: ``run_closed_loop(...) -> ClosedLoopResult`` (``.kpis`` are the Table I rows).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ecu import CalibrationError, Ecu, load_calibration
from ecu.calibration import Calibration
from plant_emulator import Plant
from plant_emulator.kpi import KpiRecorder, ShiftKpi, format_table, shift_kpis

DT = 1e-3


@dataclass
class ClosedLoopResult:
    kpis: list[ShiftKpi]
    events: list[Any]
    phases: list[tuple[float, int]]          #: (t, phase) at every phase change, in order
    kiss: list[tuple[float, float, float]]   #: (t, estimate, raw observation) at every kiss observation
    true_kiss: float                         #: m, the plant's kiss point
    faults: int                              #: OR of all ECU fault bits seen
    trace: list[dict[str, Any]] = field(default_factory=list)


def run_closed_loop(scenario: str = "default", clutch: str = "new", nominal_offset_mm: float = 0.0,
                    duration: float | None = None, calibration: Calibration | str | Path | None = None,
                    kiss_initial_mm: float | None = None, trace: bool = False) -> ClosedLoopResult:
    """Run one scenario closed loop; returns the KPI rows and what the ECU did."""
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    if nominal_offset_mm:
        cal = cal.with_nominal_offset(nominal_offset_mm * 1e-3)
    if kiss_initial_mm is not None:
        cal = cal.with_kiss_initial(kiss_initial_mm * 1e-3)
    ecu = Ecu.create(cal)
    plant = Plant.create(clutch=clutch, scenario=scenario)
    n = round((duration if duration is not None else plant.scenario.duration_s) / DT)
    rec = KpiRecorder()
    phases: list[tuple[float, int]] = []
    kiss: list[tuple[float, float, float]] = []
    rows: list[dict[str, Any]] = []
    last_phase, n_obs, faults = -1, 0, 0
    for _ in range(n):
        m = plant.measurements()
        t_k = plant.t
        cmd, status = ecu.step(m)
        plant.step(cmd, DT)
        truth = plant.truth()
        rec.record(truth)
        faults |= int(status.faults)
        if int(status.phase) != last_phase:
            last_phase = int(status.phase)
            phases.append((t_k, last_phase))
        sig = ecu.signals()
        if sig["kiss_observations"] != n_obs:
            n_obs = sig["kiss_observations"]
            kiss.append((t_k, sig["kiss_estimate"], sig["kiss_last_observation"]))
        if trace:
            row = {f"true_{k}": v for k, v in truth.items()}
            row.update({f"ecu_{k}": v for k, v in sig.items()})
            row.update(cmd_current=cmd.solenoid_current, cmd_engine_torque=cmd.engine_torque_request,
                       cmd_synchro_torque=cmd.synchro_torque, cmd_gear=cmd.gear_request)
            rows.append(row)
    true_kiss = float(plant.params.clutch.curve(clutch).x_kiss_m)
    return ClosedLoopResult(shift_kpis(rec, plant.events), list(plant.events), phases, kiss, true_kiss, faults,
                            rows)


def write_csv(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """True states and ECU signals on one time base (plant time after the step)."""
    if not rows:
        return
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description="ECU + plant closed loop in one process at 1 ms (Table I KPIs)")
    ap.add_argument("--scenario", default="default", help="scenario name or TOML path (default: default)")
    ap.add_argument("--clutch", default="new", help="clutch wear: new, medium, high (default: new)")
    ap.add_argument("--nominal-offset-mm", type=float, default=0.0,
                    help="shift the ECU's nominal clutch characteristic by this many mm (deliberately wrong)")
    ap.add_argument("--kiss-initial-mm", type=float, default=None, help="initial kiss-point estimate (mm)")
    ap.add_argument("--duration", type=float, default=None, help="seconds to run (default: the scenario's)")
    ap.add_argument("--calibration", default=None, help="ECU calibration TOML (default: the packaged one)")
    ap.add_argument("--csv", default=None, help="write true states + ECU signals to this CSV file")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        print("closed_loop: --duration must be a positive number of seconds", file=sys.stderr)
        return 2
    try:
        res = run_closed_loop(args.scenario, args.clutch, args.nominal_offset_mm, args.duration, args.calibration,
                              args.kiss_initial_mm, trace=args.csv is not None)
    except (CalibrationError, ValueError) as exc:
        print(f"closed_loop: {exc}", file=sys.stderr)
        return 2
    title = (f"scenario={args.scenario} clutch={args.clutch} nominal_offset={args.nominal_offset_mm:g} mm")
    print(format_table(res.kpis, title))
    kiss = ", ".join(f"{e * 1e3:.2f}" for _, e, _ in res.kiss)
    print(f"kiss point: true {res.true_kiss * 1e3:.2f} mm, ECU estimate after each engagement [mm]: {kiss}")
    stalls = sum(1 for e in res.events if e.kind == "STALL")
    print(f"stalls: {stalls}, ECU fault bits seen: {res.faults:#x}")
    if args.csv:
        try:
            write_csv(args.csv, res.trace)
        except OSError as exc:
            print(f"closed_loop: cannot write {args.csv}: {exc.strerror}", file=sys.stderr)
            return 2
        print(f"trace written to {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
