"""The robustness matrix: one ECU calibration against cars and sensors it was not tuned on (issue 10).

Each case is the default drive (or a named scenario) closed loop in process with one thing changed: the
realistic sensor set, the engine's torque lag, the error of the engine's reported torque, the mass, the
clutch's wear, the true characteristic's offset or gain, the pedal. The vehicle coasts while out of gear
(``gearbox.wheel_held_out_of_gear = false``): holding the wheel speed during a shift flatters it. Every case
is judged by the same criteria, the issue's:

* every planned shift completes;
* no stall and no ECU fault bit;
* lurch |dw_sl/dt| at lock-up at most half the paper's (Table I);
* the strict engagement time (gear in -> lock-up; launch: pedal press -> lock-up) within the paper's;
* on a grade, the car rolls back at most ROLLBACK_MAX_M.

E_d against the paper's is printed beside them, not judged (the paper's figures are for its own drive).

    python tools/robustness.py [--only PATTERN] [--jobs N] [--list]

Exit 0 when every case passes, 1 when one does not (the table says which and why), 2 on bad input.
``run_case`` is a pure function of a :class:`Case`, so a process pool or a Dask cluster can map it.
"""

from __future__ import annotations

import fnmatch
import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

from amt_hil.closed_loop import run_closed_loop
from ecu import CalibrationError
from hilbus.cli.common import make_parser
from plant_emulator.kpi import PAPER_TABLE_I, ShiftKpi
from plant_emulator.sensors import SensorSpec, load_sensor_set

COAST = ("gearbox.wheel_held_out_of_gear", False)  #: every case: the car coasts while out of gear
NEW_T_MAX_NM = 300.0  #: N*m, the new clutch's capacity in plant.toml (the gain cases scale it)
ROLLBACK_MAX_M = 0.05  #: m, the issue's bound on a hill start's rollback


@dataclass(frozen=True)
class Case:
    """One plant/sensor variant of a scenario; ``overrides`` are plant ``--set`` pairs (COAST is added)."""

    name: str
    what: str  #: one line for the table: what differs from the default drive
    scenario: str = "default"
    clutch: str = "new"
    nominal_offset_mm: float = 0.0  #: the ECU's nominal characteristic this far off the true one
    overrides: tuple[tuple[str, Any], ...] = ()
    sensors: str | None = None  #: a named sensor set
    torque_report: tuple[tuple[str, float], ...] = ()  #: the engine torque report's sensor fields (lag_s, gain_error..)


def _grade(percent: float) -> tuple[tuple[str, Any], ...]:
    return (("vehicle.grade_rad", math.atan(percent / 100.0)),)


def _pedal(p: int) -> Case:
    return Case(f"pedal{p}", f"pedal {p} %, upshifts at {1800 + 30 * p} rpm", scenario=f"pedal{p}")


MATRIX: tuple[Case, ...] = (
    Case("nominal", "the default drive, coasting out of gear"),
    Case("sensors-realistic", "the realistic sensor set (toothed wheels, noise, lagged torque)", sensors="realistic"),
    Case("lag-50ms", "engine torque lag 50 ms (20 nominal)", overrides=(("engine.torque_lag_s", 0.05),)),
    Case("lag-100ms", "engine torque lag 100 ms", overrides=(("engine.torque_lag_s", 0.10),)),
    Case("torque-read+10", "reported engine torque 10 % high", torque_report=(("gain_error", 0.10),)),
    Case("torque-read-10", "reported engine torque 10 % low", torque_report=(("gain_error", -0.10),)),
    Case(
        "report-lag-20ms", "torque report 20 ms late, 1 N*m noise", torque_report=(("lag_s", 0.02), ("noise_sd", 1.0))
    ),
    Case(
        "report-lag-40ms", "torque report 40 ms late, 1 N*m noise", torque_report=(("lag_s", 0.04), ("noise_sd", 1.0))
    ),
    Case("mass-1200", "vehicle 1200 kg", overrides=(("vehicle.mass_kg", 1200.0),)),
    Case("mass-1700", "vehicle 1700 kg", overrides=(("vehicle.mass_kg", 1700.0),)),
    Case("wear-medium", "medium-wear clutch (kiss 2 mm closer)", clutch="medium"),
    Case("wear-high", "high-wear clutch (kiss 4 mm closer)", clutch="high"),
    Case("offset+3mm", "the ECU's nominal characteristic 3 mm off (opening side)", nominal_offset_mm=3.0),
    Case("offset-3mm", "the ECU's nominal characteristic 3 mm off (closing side)", nominal_offset_mm=-3.0),
    Case("gain+15", "clutch capacity +15 %", overrides=(("clutch.wear.new.t_max_nm", 1.15 * NEW_T_MAX_NM),)),
    Case("gain-15", "clutch capacity -15 %", overrides=(("clutch.wear.new.t_max_nm", 0.85 * NEW_T_MAX_NM),)),
    Case("hill-4%", "hill start on 4 %: brake held, let go as the clutch takes up", "hill_start", overrides=_grade(4)),
    Case(
        "hill-8%",
        "hill start on 8 % (1-2 and 2-3: in 3rd the car cannot climb to the 3-4 point)",
        "hill_start",
        overrides=_grade(8),
    ),
    _pedal(15),
    _pedal(30),
    _pedal(50),
    _pedal(70),
    _pedal(90),
)


@dataclass(frozen=True)
class Verdict:
    """A case's result: its KPI rows and, per shift, what failed (empty: passed)."""

    case: Case
    rows: tuple[ShiftKpi, ...]
    failures: dict[str, tuple[str, ...]]  #: shift (or "run") -> failed criteria
    faults: int = 0  #: OR of the ECU's fault bits
    error: str = ""  #: the case could not run (bad input); then rows is empty

    @property
    def passed(self) -> bool:
        return not self.error and not any(self.failures.values())


def _sensor_spec(case: Case) -> SensorSpec | str | None:
    if not case.torque_report:
        return case.sensors
    base = load_sensor_set(case.sensors or "ideal", "robustness")
    return SensorSpec.from_mapping({"engine_torque": dict(case.torque_report)}, f"robustness case {case.name}", base)


def judge_row(r: ShiftKpi) -> tuple[str, ...]:
    """The criteria one shift fails (the issue's robustness criteria; module docstring). A shift the paper has
    no figure for (a downshift) is judged on completion, stall and rollback only."""
    bad: list[str] = []
    if not r.complete:
        return (r.status,)
    if r.stall:
        bad.append("stall")
    _, dt, lurch = PAPER_TABLE_I.get(r.name, (math.nan, math.inf, math.inf))
    if not r.slip_accel_lockup <= 0.5 * lurch:
        bad.append(f"lurch {r.slip_accel_lockup:.0f} > {0.5 * lurch:.0f}")
    if not r.dt_gear_in <= dt:
        bad.append(f"dt {r.dt_gear_in:.2f} > {dt:.2f}")
    if math.isfinite(r.rollback_m) and r.rollback_m > ROLLBACK_MAX_M:
        bad.append(f"rollback {r.rollback_m:.3f} m")
    return tuple(bad)


def run_case(case: Case) -> Verdict:
    """Run one case closed loop and judge it (picklable in and out: map it over a pool)."""
    try:
        res = run_closed_loop(
            case.scenario,
            case.clutch,
            nominal_offset_mm=case.nominal_offset_mm,
            overrides=dict((*case.overrides, COAST)),
            sensors=_sensor_spec(case),
        )
    except (CalibrationError, ValueError) as exc:
        return Verdict(case, (), {"run": ("error",)}, error=str(exc))
    failures = {r.name: judge_row(r) for r in res.kpis}
    if res.faults:
        failures["run"] = (f"ECU fault bits {res.faults:#x}",)
    if any(e.kind == "STALL" for e in res.events):
        failures.setdefault("run", ())
        failures["run"] += ("stall",)
    return Verdict(case, tuple(res.kpis), failures, res.faults)


def _cell(r: ShiftKpi, bad: tuple[str, ...]) -> str:
    if not r.complete:
        return f"{r.status.upper()}"
    mark = "" if not bad else " X"
    return f"{r.dt_gear_in:.2f}s {r.slip_accel_lockup:3.0f} {r.E_d:4.0f}J{mark}"


def format_matrix(verdicts: Sequence[Verdict]) -> str:
    """One line per case: per shift strict dt, lurch and E_d (X where a criterion fails), then the verdict."""
    shifts = list(PAPER_TABLE_I)
    paper = " | ".join(f"{n}: {dt:.2f}s {0.5 * a:3.0f} {e_d:4.0f}J" for n, (e_d, dt, a) in PAPER_TABLE_I.items())
    lines = [
        "robustness matrix: per shift strict dt [s], lurch [rad/s2], E_d [J]; X = a criterion failed",
        f"{'limits':18s} {paper}  (dt and lurch judged: the paper's dt, half its lurch; E_d shown only)",
    ]
    for v in verdicts:
        if v.error:
            lines.append(f"{v.case.name:18s} ERROR {v.error}")
            continue
        by = {r.name: r for r in v.rows}
        cells = " | ".join(f"{n}: {_cell(by[n], v.failures.get(n, ())) if n in by else '-'}" for n in shifts)
        why = "; ".join(f"{k} {', '.join(b)}" for k, b in v.failures.items() if b)
        lines.append(f"{v.case.name:18s} {cells}  {'PASS' if v.passed else 'FAIL: ' + why}")
    n_pass = sum(v.passed for v in verdicts)
    lines.append(f"{n_pass} of {len(verdicts)} cases pass")
    return "\n".join(lines)


def select(pattern: str | None) -> list[Case]:
    """The cases whose name matches the glob ``pattern`` (all without one)."""
    return [c for c in MATRIX if pattern is None or fnmatch.fnmatch(c.name, pattern)]


def main(argv: list[str] | None = None) -> int:
    """``python tools/robustness.py``: run the matrix (or a part), print it; exit 1 if a case fails."""
    ap = make_parser("robustness", "the robustness matrix: one calibration, cars and sensors it was not tuned on")
    ap.add_argument("--only", default=None, help="run only the cases whose name matches this glob, e.g. 'pedal*'")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    args = ap.parse_args(argv)
    cases = select(args.only)
    if args.list:
        print("\n".join(f"{c.name:18s} {c.what}" for c in MATRIX))
        return 0
    if not cases:
        print(f"robustness: --only {args.only!r} matches no case (see --list)", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("robustness: --jobs must be >= 1", file=sys.stderr)
        return 2
    if args.jobs == 1:
        verdicts = [run_case(c) for c in cases]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            verdicts = list(pool.map(run_case, cases))
    print(format_matrix(verdicts))
    if any(v.error for v in verdicts):
        return 2
    return 0 if all(v.passed for v in verdicts) else 1


if __name__ == "__main__":
    raise SystemExit(main())
