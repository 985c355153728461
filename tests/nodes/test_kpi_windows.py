"""Table I KPIs of an engagement that locks, breaks away and re-locks: the figures come from the FINAL
lock-up of the shift's window (before the next shift request), and the break-away is counted. A synthetic
true-state sequence with known answers (constant slip power, so E_d is power x time), no plant."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pytest

from plant_emulator.kpi import KpiRecorder, format_table, shift_kpis

DT = 1e-3
P_SLIP_W = 1000.0  # clutch dissipation while slipping [W]
T_PEDAL, T_TORQUE, T_LOCK1, T_BREAK, T_LOCK2 = 0.1, 0.3, 0.8, 1.0, 1.5  # launch [s]
T_REQ12, T_OPEN12, T_IN12, T_TQ12, T_LOCK12 = 2.5, 2.55, 2.7, 2.75, 2.9  # 1-2 upshift [s]
T_END = 3.2


@dataclass(frozen=True)
class Ev:
    t: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)


def _slipping(t: float) -> bool:
    return (T_PEDAL <= t < T_LOCK1) or (T_BREAK <= t < T_LOCK2) or (T_OPEN12 <= t < T_LOCK12)


def _recording() -> KpiRecorder:
    rec = KpiRecorder()
    dissipated = 0.0
    for k in range(round(T_END / DT) + 1):
        t = k * DT
        transmitting = T_TORQUE <= t < T_REQ12 or t >= T_TQ12
        rec.record(
            {
                "t": t,
                "omega_e": 150.0,
                "T_c": 50.0 if transmitting else 0.0,
                "dissipated": dissipated,
                "vehicle_accel": 0.0,
                "gear": 1 if t < T_IN12 else 2,
                "pedal": 0.3 if t >= T_PEDAL else 0.0,
                "omega_w": 0.0 if t < T_TORQUE else 5.0,
            }
        )
        if _slipping(t):
            dissipated += P_SLIP_W * DT  # over [t, t + DT)
    return rec


EVENTS = [
    Ev(T_LOCK1, "LOCKUP", {"slip_accel_before": -50.0}),
    Ev(T_BREAK, "BREAKAWAY"),
    Ev(T_LOCK2, "LOCKUP", {"slip_accel_before": -120.0}),
    Ev(T_REQ12, "SHIFT_REQUEST", {"from_gear": 1, "direction": 1}),
    Ev(T_OPEN12, "BREAKAWAY"),  # the clutch opening for the upshift: not a break-away of an engagement
    Ev(T_IN12, "GEAR_IN", {"gear": 2}),
    Ev(T_LOCK12, "LOCKUP", {"slip_accel_before": 80.0}),
]


def test_relocking_engagement_reports_the_final_lock_and_counts_the_breakaway():
    launch, up = shift_kpis(_recording(), EVENTS)
    assert (launch.name, up.name) == ("N-1", "1-2")
    assert launch.t_lockup == pytest.approx(T_LOCK2)
    assert launch.dt_engagement == pytest.approx(T_LOCK2 - T_TORQUE, abs=DT)
    assert launch.dt_shift == pytest.approx(T_LOCK2 - T_PEDAL, abs=DT)
    slip_time = (T_LOCK1 - T_PEDAL) + (T_LOCK2 - T_BREAK)  # both slipping spans of the engagement
    assert launch.E_d == pytest.approx(P_SLIP_W * slip_time, abs=2 * P_SLIP_W * DT)
    assert launch.slip_accel_lockup == 120.0
    assert launch.breakaways == 1
    # the next shift's lock-up is not the launch's; its opening break-away is not counted
    assert up.t_lockup == pytest.approx(T_LOCK12) and up.slip_accel_lockup == 80.0
    assert up.breakaways == 0
    assert up.E_d == pytest.approx(P_SLIP_W * (T_LOCK12 - T_IN12), abs=2 * P_SLIP_W * DT)


def test_single_lock_is_unchanged_and_the_table_keeps_its_format():
    single = [e for e in EVENTS if e.t not in (T_LOCK1, T_BREAK)]
    launch, _ = shift_kpis(_recording(), single)
    assert launch.t_lockup == pytest.approx(T_LOCK2) and launch.breakaways == 0
    plain = format_table(shift_kpis(_recording(), single)).splitlines()
    assert "breaks" not in plain[0] and len(plain[0]) == 6 + 10 + 10 + 10 + 9 + 9 + 9 + 14 + 13 + 9 + 8 + 7
    relocked = format_table(shift_kpis(_recording(), EVENTS)).splitlines()
    assert relocked[0] == plain[0] + f"{'breaks':>8}"
    assert relocked[2].split()[-1] == "1" and relocked[3].split()[-1] == "0"
    assert all(len(a) + 8 == len(b) for a, b in zip(plain[:-1], relocked[:-1], strict=True))
    assert plain[-1] == relocked[-1] and plain[-1].startswith("dt ours: new gear in")  # the readings, named


def test_no_lock_in_the_window_leaves_the_shift_incomplete():
    no_relock = [e for e in EVENTS if e.t != T_LOCK2]
    launch, _ = shift_kpis(_recording(), no_relock)
    assert launch.t_lockup == pytest.approx(T_LOCK1)  # the last lock before the 1-2 request
    only_break = [e for e in EVENTS if e.t not in (T_LOCK1, T_LOCK2)]
    launch, _ = shift_kpis(_recording(), only_break)
    assert not launch.complete and math.isnan(launch.E_d) and launch.breakaways == 1
