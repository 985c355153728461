"""Gearshift KPIs of the paper's Table I, computed from the plant's TRUE states and events only.

Per shift (N-1 launch, then each upshift):
- ``E_d`` = int omega_sl*T_c dt (eq. 22) from the new gear being in (launch: the pedal press) to
  lock-up, from the plant's exact running integral of the clutch dissipation (J);
- ``t_lockup`` = the FINAL lock-up of the shift's window (before the next shift request / end of run): an
  engagement that locks, breaks away and re-locks ends at its last lock; ``breakaways`` counts the
  BREAKAWAY events between the start of torque transmission and that lock;
- ``dt_engagement`` = t_lockup - t_torque, t_torque = first instant after the new gear is in (launch:
  after the pedal press) at which the true |T_c| exceeds ``torque_threshold`` (s);
- ``dt_shift`` = t_lockup - t_request (driver's shift request; launch: pedal press) (s);
- ``ShiftKpi.dt_gear_in`` = t_lockup - t_gear_in (launch: pedal press), the strict reading of Table I's dt
  and the headline of every table; ``dt_engagement`` (from the first torque) is the most favourable one;
- ``ShiftKpi.status``: ``complete`` or why not (stalled, gear not in, no clutch torque, no lock-up);
- ``slip_accel_lockup`` = |d omega_sl/dt| just before lock-up, from the LOCKUP event (model derivative);
- ``omega_e_min`` over [t_request, t_lockup + window]; ``stall`` = a STALL event happened during the shift;
- ``rollback_m`` = the largest backward travel r_w*(theta(t_request) - min theta) over the samples in
  [t_request, t_next) (launch: from the pedal press), theta the wheel angle integrated (trapezoid) over the
  1 ms samples of omega_w; computed when the tracker is given the wheel radius (:func:`rollback_radius`: a
  run on a grade or with the brake), else NaN;
- ``jerk_peak`` = max |d a_vehicle/dt| over (t_lockup, min(t_lockup + window, next shift request)] (m/s^3),
  unfiltered: a_vehicle is the plant's true r_w*d(omega_w)/dt (the model's derivative at each 1 ms sample,
  tyre without slip), differenced between consecutive samples. The 1 s window covers two to three periods of
  the 1st-gear shuffle, so it sees the lock-up itself, the driveline oscillation it excites and the ECU's
  engine-torque hand-over after it; nothing is smoothed away.
Nothing here reads the ECU.

The windows on the 1 ms samples (after each step), exactly: "the sample at t" is the first sample with
time >= t - 1e-12 (the last sample if none); t_next is the next shift's request (inf for the last shift).
E_d is dissipated at the lock-up sample minus dissipated at the sample BEFORE the gear-in sample; t_torque
is searched from the gear-in sample while the sample time is < t_next; lock-ups and break-aways count from
t_torque - 1 ms; the jerk takes the differences ending at the samples after the lock-up sample, up to and
including the sample at min(t_lockup + window, t_next); omega_e_min runs from the request's sample to the
sample at min(t_lockup + window, t_next) included (no lock-up: to the sample at t_next, or the end of run);
a STALL counts in [t_request, t_lockup + window] (no lock-up: [t_request, t_next or the last sample]), not
cut at t_next. A launch is the first sample with pedal > pedal_on, if the car is then in 1st, at rest
(|omega_w| < 0.5 rad/s) or with the clutch open (|T_c| <= torque_threshold: rolling back on a grade).

Two ways to get the rows, one implementation: :class:`ShiftKpiTracker`, fed online after each step (the
step's events, then the truth), holds O(1) per shift in progress; :class:`KpiRecorder` keeps the KPI
signals of every cycle (60 B) for callers that hand over the events only at the end, and
:func:`shift_kpis` replays such a recording through the tracker. The row type, the paper's figures and the
printed table live in :mod:`plant_emulator.shift_kpi`, the tracker in :mod:`plant_emulator.kpi_tracker`;
everything is importable from here.

In a loop that steps the plant::

    tracker, seen = ShiftKpiTracker(), 0
    for ...:
        plant.step(cmd, dt)
        tracker.on_events(plant.events[seen:])
        seen = len(plant.events)
        tracker.on_sample(plant.truth())
    rows = tracker.finish()
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterable, Mapping
from typing import Any

from .kpi_tracker import ShiftKpiTracker
from .shift_kpi import PAPER_TABLE_I, ShiftKpi, format_table, unfinished, unfinished_line, with_unreached

__all__ = [
    "PAPER_TABLE_I",
    "KpiRecorder",
    "ShiftKpi",
    "ShiftKpiTracker",
    "format_table",
    "planned_shifts",
    "rollback_radius",
    "shift_kpis",
    "unfinished",
    "unfinished_line",
    "with_unreached",
]


def planned_shifts(scenario: Any) -> list[tuple[str, int]]:
    """The shifts a scenario plans, as (row name, to_gear): the launch when it starts at rest in 1st with the
    pedal pressed later on, then one per shift rule."""
    out: list[tuple[str, int]] = []
    ini = scenario.initial
    if ini.gear == 1 and abs(ini.vehicle_speed_m_s) < 1e-9 and max(scenario.pedal_value) > 0.0:
        out.append(("N-1", 1))
    for rule in scenario.shifts:
        to = rule.from_gear + rule.direction
        out.append((f"{rule.from_gear}-{to}", to))
    return out


class KpiRecorder:
    """Collects the few true signals the KPIs need, one call per bus cycle (after ``plant.step``).

    Packed float64/int arrays (60 bytes a cycle, exact values), not Python lists of objects: this grows
    with the run (~216 MB a simulated hour). A caller that sees the plant's events as they happen should
    feed a :class:`ShiftKpiTracker` instead (flat memory, the same rows)."""

    FIELDS = ShiftKpiTracker.FIELDS

    def __init__(self) -> None:
        self.t = array("d")
        self.omega_e = array("d")
        self.T_c = array("d")
        self.dissipated = array("d")
        self.vehicle_accel = array("d")
        self.gear = array("i")
        self.pedal = array("d")
        self.omega_w = array("d")

    def record(self, truth: Mapping[str, Any]) -> None:
        self.t.append(truth["t"])
        self.omega_e.append(truth["omega_e"])
        self.T_c.append(truth["T_c"])
        self.dissipated.append(truth["dissipated"])
        self.vehicle_accel.append(truth["vehicle_accel"])
        self.gear.append(truth["gear"])
        self.pedal.append(truth["pedal"])
        self.omega_w.append(truth["omega_w"])


def rollback_radius(params: Any, scenario: Any) -> float | None:
    """The wheel radius [m] the rows' rollback is computed with, for a run on a grade or with the brake; None
    otherwise (on the flat without the brake there is nothing to roll back, and the tables stay as they were)."""
    if params.vehicle.grade_rad != 0.0 or scenario.uses_brake:
        return float(params.vehicle.wheel_radius_m)
    return None


def shift_kpis(
    rec: KpiRecorder,
    events: Iterable[Any],
    torque_threshold: float = 2.0,
    window: float = 1.0,
    pedal_on: float = 0.01,
    wheel_radius_m: float | None = None,
) -> list[ShiftKpi]:
    """KPIs of every shift found in a recording: the launch from rest, then each shift request. Replays the
    recording through :class:`ShiftKpiTracker` (the one implementation): each event just before the first
    sample later than it (and after every event listed before it)."""
    events = list(events)
    n = len(rec.t)
    if not n:
        return []
    tr = ShiftKpiTracker(torque_threshold, window, pedal_on, wheel_radius_m)
    # suffix minimum of the event times: events[:k] is the prefix that holds every event earlier than a sample
    suf = [math.inf] * (len(events) + 1)
    for k in range(len(events) - 1, -1, -1):
        t = events[k].t
        suf[k] = t if t < suf[k + 1] else suf[k + 1]
    j = 0
    ts, we, tc, ed, va, gear, pedal, ww = (
        rec.t,
        rec.omega_e,
        rec.T_c,
        rec.dissipated,
        rec.vehicle_accel,
        rec.gear,
        rec.pedal,
        rec.omega_w,
    )
    sample = tr._sample
    for i in range(n):
        t = ts[i]
        if suf[j] < t:
            k = j
            while suf[k] < t:
                k += 1
            tr.on_events(events[j:k])
            j = k
        sample(t, we[i], tc[i], ed[i], va[i], gear[i], pedal[i], ww[i])
    tr.on_events(events[j:])
    return tr.finish()
