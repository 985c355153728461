"""The streaming Table I KPI tracker (plant_emulator.kpi.ShiftKpiTracker) against the batch definition it
replaced, kept here verbatim as the independent reference (``_reference_shift_kpis``): the rows must be
equal field by field, bit for bit (NaN where the reference has NaN), for real closed-loop and open-loop
drives of the plant, for small synthetic streams with known answers (break-away and re-lock, no lock-up,
stall, a shift request inside the jerk window, a launch not from rest) and for randomised streams full of
same-instant events; and the tracker's memory does not grow with the run.

Size (over 400 lines): it carries the batch reference verbatim, which is the point of it.
"""

from __future__ import annotations

import math
import random
import struct
import tracemalloc
from dataclasses import dataclass, field, fields
from typing import Any

import pytest

from ecu import Ecu, load_calibration
from hilbus.bench import Bench, Step, cycles
from hilbus.contract.protocols import Controller
from plant_emulator import Plant
from plant_emulator.demo import OpenLoopSequence
from plant_emulator.kpi import KpiRecorder, ShiftKpi, ShiftKpiTracker, format_table, shift_kpis

DT = 1e-3


# -- the reference: the batch algorithm as it was in plant_emulator/kpi.py (do not "fix" it here) ---------
def _index_at(ts: Any, t: float) -> int:
    """First sample index with time >= t (len(ts) if none)."""
    lo, hi = 0, len(ts)
    while lo < hi:
        mid = (lo + hi) // 2
        if ts[mid] < t - 1e-12:
            lo = mid + 1
        else:
            hi = mid
    return lo


def _reference_starts(rec, events, pedal_on: float, torque_threshold: float) -> list[tuple[str, int, float, float]]:
    """(name, to_gear, t_request, t_gear_in) of the launch (if any) and of each shift request."""
    starts: list[tuple[str, int, float, float]] = []
    # launch: the pedal is pressed in 1st with the car at rest or the clutch open (a rolling launch)
    for i, p in enumerate(rec.pedal):
        if p > pedal_on:
            if rec.gear[i] == 1 and (abs(rec.omega_w[i]) < 0.5 or abs(rec.T_c[i]) <= torque_threshold):
                starts.append(("N-1", 1, rec.t[i], rec.t[i]))
            break
    for e in events:
        if e.kind != "SHIFT_REQUEST":
            continue
        g0 = int(e.detail.get("from_gear", 0))
        g1 = g0 + int(e.detail.get("direction", 1))
        gin = next((x.t for x in events if x.kind == "GEAR_IN" and x.t >= e.t and x.detail.get("gear") == g1), math.nan)
        starts.append((f"{g0}-{g1}", g1, e.t, gin))
    return starts


def _reference_t_torque(rec, t_in: float, t_next: float, torque_threshold: float) -> float:
    """First sample time from the gear-in sample (before t_next) with |T_c| above the threshold (NaN: none)."""
    ts = rec.t
    if math.isfinite(t_in):
        for i in range(_index_at(ts, t_in), len(ts)):
            if ts[i] >= t_next:
                break
            if abs(rec.T_c[i]) > torque_threshold:
                return ts[i]
    return math.nan


def _reference_jerk(rec, i_lk: int, i_end: int) -> float:
    ts, jerk = rec.t, 0.0
    for i in range(i_lk + 1, i_end + 1):
        h = ts[i] - ts[i - 1]
        if h > 0:
            jerk = max(jerk, abs(rec.vehicle_accel[i] - rec.vehicle_accel[i - 1]) / h)
    return jerk


def _reference_shift_kpis(
    rec, events, torque_threshold: float = 2.0, window: float = 1.0, pedal_on: float = 0.01
) -> list[ShiftKpi]:
    """KPIs of every shift found in the recording: the launch from rest, then each upshift request."""
    events = list(events)
    ts = rec.t
    if not ts:
        return []
    lockups = [e for e in events if e.kind == "LOCKUP"]
    breakaways = [e.t for e in events if e.kind == "BREAKAWAY"]
    stalls = [e.t for e in events if e.kind == "STALL"]
    starts = _reference_starts(rec, events, pedal_on, torque_threshold)
    out = []
    for n, (name, g1, t_req, t_in) in enumerate(starts):
        t_next = starts[n + 1][2] if n + 1 < len(starts) else math.inf
        t_lk = acc = math.nan
        n_break = 0
        t_tq = _reference_t_torque(rec, t_in, t_next, torque_threshold)
        if math.isfinite(t_tq):
            locks = [e for e in lockups if t_tq - 1e-3 <= e.t < t_next]
            if locks:
                lk = locks[-1]  # a lock, break-away and re-lock engagement ends at its last lock
                t_lk = lk.t
                acc = abs(float(lk.detail.get("slip_accel_before", math.nan)))
            t_last = t_lk if locks else t_next
            n_break = sum(1 for b in breakaways if t_tq - 1e-3 <= b < t_last)
        e_d = dts = dte = jerk = math.nan
        if math.isfinite(t_lk):
            i_in = max(_index_at(ts, t_in) - 1, 0)
            i_lk = min(_index_at(ts, t_lk), len(ts) - 1)
            e_d = rec.dissipated[i_lk] - rec.dissipated[i_in]
            dte = t_lk - t_tq
            dts = t_lk - t_req
            jerk = _reference_jerk(rec, i_lk, min(_index_at(ts, min(t_lk + window, t_next)), len(ts) - 1))
            t_win_end = t_lk + window
        else:
            t_win_end = t_next if math.isfinite(t_next) else ts[-1]
        i_a = _index_at(ts, t_req)
        i_b = min(_index_at(ts, min(t_win_end, t_next)), len(ts) - 1)
        w_min = min(rec.omega_e[i_a : i_b + 1]) if i_b >= i_a else math.nan
        stall = any(t_req <= s <= max(t_win_end, t_req) for s in stalls)
        out.append(ShiftKpi(name, g1, t_req, t_in, t_tq, t_lk, e_d, dte, dts, acc, w_min, jerk, stall, n_break))
    return out


# -- comparison ----------------------------------------------------------------------------------------------
def _bits(v: Any) -> Any:
    """A value as compared: floats by their IEEE bits (any NaN equal to any NaN, -0.0 != 0.0), else as is."""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else struct.pack("<d", v)
    return (type(v).__name__, v)


def _diff(got: list[ShiftKpi], want: list[ShiftKpi]) -> list[str]:
    out = [f"{len(got)} rows, reference {len(want)}"] if len(got) != len(want) else []
    for k, (g, w) in enumerate(zip(got, want, strict=False)):
        for f in fields(ShiftKpi):
            a, b = getattr(g, f.name), getattr(w, f.name)
            if _bits(a) != _bits(b):
                out.append(f"row {k} ({w.name}) {f.name}: {a!r} != reference {b!r}")
    return out


def assert_same_rows(got: list[ShiftKpi], want: list[ShiftKpi]) -> None:
    diff = _diff(got, want)
    assert not diff, "\n".join(diff)


# -- real drives ---------------------------------------------------------------------------------------------
@dataclass
class Drive:
    """One drive with the tracker fed online (as a node would) and the batch recording next to it."""

    live: list[ShiftKpi]
    rec: KpiRecorder
    events: list[Any]

    @property
    def reference(self) -> list[ShiftKpi]:
        return _reference_shift_kpis(self.rec, self.events)


def _drive(plant: Plant, controller: Controller, n: int) -> Drive:
    """Step ``plant`` and ``controller`` n times on the bench (hilbus.bench); after each step feed the
    tracker the step's new events then the truth, and record the KpiRecorder."""
    tracker, rec = ShiftKpiTracker(), KpiRecorder()
    seen = 0

    def feed(step: Step) -> None:
        nonlocal seen
        truth = step.truth()
        tracker.on_events(plant.events[seen:])
        seen = len(plant.events)
        tracker.on_sample(truth)
        rec.record(truth)

    Bench(plant, controller, observers=[feed]).run(n)
    return Drive(tracker.finish(), rec, list(plant.events))


def closed_loop_drive(
    scenario: str,
    clutch: str = "new",
    nominal_offset_mm: float = 0.0,
    kiss_initial_mm: float | None = None,
    duration: float | None = None,
) -> Drive:
    cal = load_calibration(None)
    if nominal_offset_mm:
        cal = cal.with_nominal_offset(nominal_offset_mm * 1e-3)
    if kiss_initial_mm is not None:
        cal = cal.with_kiss_initial(kiss_initial_mm * 1e-3)
    ecu = Ecu.create(cal)
    plant = Plant.create(clutch=clutch, scenario=scenario)
    return _drive(plant, ecu, cycles(duration if duration is not None else plant.scenario.duration_s))


CLOSED_LOOP = [
    pytest.param(dict(scenario="default"), id="default"),
    pytest.param(dict(scenario="launch_1_2"), id="launch_1_2"),
    pytest.param(dict(scenario="default", clutch="high"), id="default-wear-high"),
    pytest.param(dict(scenario="downshift"), id="downshift"),
    pytest.param(dict(scenario="pedal70", clutch="medium"), id="pedal70-wear-medium"),
    pytest.param(dict(scenario="default", nominal_offset_mm=2.0, kiss_initial_mm=14.0), id="default-miscalibrated"),
]


@pytest.mark.parametrize("kw", CLOSED_LOOP)
def test_tracker_equals_the_batch_reference_on_closed_loop_drives(kw):
    d = closed_loop_drive(**kw)
    ref = d.reference
    assert len(ref) >= 2 and ref[0].name == "N-1" and all(r.complete for r in ref), format_table(ref)
    assert_same_rows(d.live, ref)
    assert_same_rows(shift_kpis(d.rec, d.events), ref)  # the replay wrapper: the same rows again


def test_downshift_drive_has_the_3_2_row():
    d = closed_loop_drive("downshift")
    assert [r.name for r in d.live] == [r.name for r in d.reference] == ["N-1", "1-2", "2-3", "3-2"]


@pytest.mark.parametrize(
    "scenario, clutch, launch_s, close_s",
    [
        ("default", "new", 3.0, 0.8),  # the demo drive: five shifts, harsh lock-ups, break-aways
        ("launch_1_2", "new", 0.6, 0.8),  # launch stalls the engine; the 1-2 then never completes
        ("default", "high", 1.0, 0.3),  # a stall during the launch
    ],
)
def test_tracker_equals_the_batch_reference_on_open_loop_drives(scenario, clutch, launch_s, close_s):
    """The demo's fixed command sequence (no ECU), also with abrupt clutch closing: harsher engagements
    (break-aways, slip reversals, stalls) than the ECU ever makes."""
    plant = Plant.create(clutch=clutch, scenario=scenario)
    plant.x[0] = 150.0  # engine above idle, as tests/plant/jit_probe.py starts it
    seq = OpenLoopSequence(plant, launch_s=launch_s, close_s=close_s)
    d = _drive(plant, seq, cycles(plant.scenario.duration_s))
    ref = d.reference
    assert ref and ref[0].name == "N-1"
    assert_same_rows(d.live, ref)
    assert_same_rows(shift_kpis(d.rec, d.events), ref)


# -- synthetic streams ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Ev:
    t: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)


def _sample(t: float, **kw: Any) -> dict[str, Any]:
    s = {
        "t": t,
        "omega_e": 150.0,
        "T_c": 0.0,
        "dissipated": 0.0,
        "vehicle_accel": 0.0,
        "gear": 1,
        "pedal": 0.0,
        "omega_w": 0.0,
    }
    s.update(kw)
    return s


def _feed(samples: list[dict[str, Any]], events: list[Ev], **kw: Any) -> tuple[list[ShiftKpi], ...]:
    """(tracker rows, reference rows): each event fed just before the first sample at or after it, as the
    plant's events of a step are fed before the sample that ends the step."""
    tracker, rec = ShiftKpiTracker(**kw), KpiRecorder()
    j = 0
    for s in samples:
        k = j
        while k < len(events) and events[k].t <= s["t"]:
            k += 1
        tracker.on_events(events[j:k])
        j = k
        tracker.on_sample(s)
        rec.record(s)
    tracker.on_events(events[j:])
    rows = tracker.finish()
    ref = _reference_shift_kpis(rec, events, **kw)
    assert_same_rows(rows, ref)
    assert_same_rows(shift_kpis(rec, events, **kw), ref)
    return rows, ref


def _stream(
    t_end: float,
    launch: float = 0.1,
    torque: tuple[tuple[float, float], ...] = ((0.3, 99.0),),
    slip: tuple[tuple[float, float], ...] = (),
    gear_in: tuple[tuple[float, int], ...] = (),
    omega_e=lambda t: 150.0,
    accel=lambda t: 0.0,
    moving_from: float = 0.3,
) -> list[dict[str, Any]]:
    """1 ms samples: pedal from ``launch``, |T_c| = 50 inside the ``torque`` spans, 1 kW of slip power inside
    the ``slip`` spans (so E_d is power x time), gear changes at ``gear_in``."""
    out, diss, gear = [], 0.0, 1
    for k in range(round(t_end / DT) + 1):
        t = k * DT
        for tg, g in gear_in:
            if abs(t - tg) < DT / 2:
                gear = g
        tc = 50.0 if any(a <= t < b for a, b in torque) else 0.0
        out.append(
            _sample(
                t,
                omega_e=omega_e(t),
                T_c=tc,
                dissipated=diss,
                vehicle_accel=accel(t),
                gear=gear,
                pedal=0.3 if t >= launch else 0.0,
                omega_w=5.0 if t >= moving_from else 0.0,
            )
        )
        if any(a <= t < b for a, b in slip):
            diss += 1000.0 * DT
    return out


def test_breakaway_and_relock_end_the_shift_at_the_last_lock():
    samples = _stream(3.0, slip=((0.1, 0.8), (1.0, 1.5)), accel=lambda t: 2.0 if t >= 1.5 + DT / 2 else 0.0)
    events = [
        Ev(0.8, "LOCKUP", {"slip_accel_before": -50.0}),
        Ev(1.0, "BREAKAWAY"),
        Ev(1.5, "LOCKUP", {"slip_accel_before": -120.0}),
    ]
    (launch,), _ = _feed(samples, events)
    assert launch.t_lockup == 1.5 and launch.slip_accel_lockup == 120.0 and launch.breakaways == 1
    assert launch.E_d == pytest.approx(1000.0 * 1.2, abs=2.0)
    assert launch.jerk_peak == pytest.approx(2.0 / DT)  # the accel step one sample after the final lock
    # (a step between the sample before the lock-up and the lock-up sample is outside (t_lockup, ...])
    samples = _stream(3.0, slip=((0.1, 0.8), (1.0, 1.5)), accel=lambda t: 2.0 if t >= 1.5 - DT / 2 else 0.0)
    assert _feed(samples, events)[0][0].jerk_peak == 0.0
    # the first lock-up's window is (0.8, 1.8]: the re-lock moves it to (1.5, 2.5]
    samples = _stream(
        3.0,
        slip=((0.1, 0.8), (1.0, 1.5)),
        accel=lambda t: 2.0 if t >= 1.1 else 0.0,
        omega_e=lambda t: 60.0 if 2.2 <= t < 2.3 else 150.0,
    )
    (launch,), _ = _feed(samples, events)
    assert launch.jerk_peak == 0.0 and launch.omega_e_min == 60.0


def test_a_shift_without_lockup_is_a_nan_row():
    samples = _stream(2.0, slip=((0.1, 2.0),), omega_e=lambda t: 120.0 - 10.0 * t)
    (launch,), _ = _feed(samples, [Ev(0.5, "BREAKAWAY"), Ev(1.0, "BREAKAWAY")])
    assert not launch.complete and launch.t_torque == 0.3 and launch.breakaways == 2
    for name in ("t_lockup", "E_d", "dt_engagement", "dt_shift", "slip_accel_lockup", "jerk_peak"):
        assert math.isnan(getattr(launch, name)), name
    assert launch.omega_e_min == 100.0 and not launch.stall  # over [t_request, end of run]
    # a request that never gets its gear: NaN from the gear-in on, the previous shift ends at its request
    events = [Ev(0.6, "LOCKUP", {"slip_accel_before": 3.0}), Ev(1.0, "SHIFT_REQUEST", {"from_gear": 1})]
    launch, up = _feed(_stream(2.0), events)[0]
    assert launch.complete and up.name == "1-2" and math.isnan(up.t_gear_in) and math.isnan(up.t_torque)
    assert not up.complete and up.omega_e_min == 150.0


def test_a_stall_is_reported_for_the_shift_it_happens_in():
    samples = _stream(3.0, omega_e=lambda t: 40.0 if t >= 2.0 else 150.0)
    events = [
        Ev(0.6, "LOCKUP"),
        Ev(1.5, "SHIFT_REQUEST", {"from_gear": 1}),
        Ev(1.8, "GEAR_IN", {"gear": 2}),
        Ev(2.0 - 0.4 * DT, "STALL", {"omega_e": 49.0}),
    ]
    launch, up = _feed(samples, events)[0]
    assert not launch.stall and up.stall and math.isnan(launch.slip_accel_lockup)
    assert up.t_torque == pytest.approx(1.8) and math.isnan(up.t_lockup) and up.omega_e_min == 40.0
    # the stall window of a locked shift is [t_request, t_lockup + window], even past the next request
    events = [Ev(0.6, "LOCKUP"), Ev(1.2, "SHIFT_REQUEST", {"from_gear": 1}), Ev(1.5, "STALL")]
    launch, up = _feed(samples, events)[0]
    assert launch.stall and up.stall


def test_a_shift_request_inside_the_jerk_window_closes_it():
    accel = lambda t: 0.0 if t < 1.2 else (1.0 if t < 1.5 else 3.0)  # noqa: E731
    samples = _stream(
        3.0,
        accel=accel,
        omega_e=lambda t: 70.0 if 1.3 <= t < 1.4 else 150.0,
        torque=((0.3, 1.3), (1.6, 3.0)),
        gear_in=((1.55, 2),),
    )
    events = [
        Ev(0.9995, "LOCKUP", {"slip_accel_before": 10.0}),
        Ev(1.3, "SHIFT_REQUEST", {"from_gear": 1}),
        Ev(1.55, "GEAR_IN", {"gear": 2}),
        Ev(1.7, "LOCKUP", {"slip_accel_before": 20.0}),
    ]
    launch, up = _feed(samples, events)[0]
    # launch window (1.0, min(2.0, 1.3)]: sees the 1 m/s^2 step at 1.2, not the one at 1.5; omega_e_min up to
    # the request's sample (1.3) included
    assert launch.t_lockup == 0.9995 and launch.jerk_peak == pytest.approx(1.0 / DT)
    assert launch.omega_e_min == 70.0
    assert up.t_lockup == 1.7 and up.t_gear_in == 1.55 and up.t_torque == pytest.approx(1.6)
    assert up.jerk_peak == 0.0 and up.omega_e_min == 70.0


def test_a_rolling_launch_is_a_launch_but_a_press_with_the_clutch_closed_is_not():
    events = [Ev(0.6, "LOCKUP"), Ev(1.0, "SHIFT_REQUEST", {"from_gear": 1}), Ev(1.2, "GEAR_IN", {"gear": 2})]
    # already rolling (rolled back on a grade, say) with the clutch open when the pedal is pressed: a launch
    rows, _ = _feed(_stream(2.0, moving_from=0.0), events)
    assert [r.name for r in rows] == ["N-1", "1-2"] and rows[0].t_request == pytest.approx(0.1)
    # rolling and the clutch already transmitting at the press: driving on, not a launch
    rows, _ = _feed(_stream(2.0, moving_from=0.0, torque=((0.0, 99.0),)), events)
    assert [r.name for r in rows] == ["1-2"]
    assert [r.name for r in _feed(_stream(1.0, launch=5.0), [])[0]] == []  # no press: no launch
    # only the first press counts: in 2nd there, so no launch although it is in 1st at rest later
    samples = _stream(2.0, gear_in=((0.0, 2), (0.5, 1)))
    assert _feed(samples, [Ev(0.6, "LOCKUP")])[0] == []
    assert _feed([], [Ev(0.6, "SHIFT_REQUEST")])[0] == []  # no samples: no rows


def test_lockups_just_before_torque_and_same_instant_events():
    """Events exactly at sample instants, at a step's start (t_k, as the plant stamps events before its
    first sub-step), a LOCKUP up to 1 ms before t_torque, a GEAR_IN at the request's instant."""
    samples = _stream(2.5, torque=((0.3, 0.9), (1.2, 2.5)))
    for t_lock in (0.299, 0.2995, 0.3, 0.2989):
        events = [
            Ev(t_lock, "BREAKAWAY"),
            Ev(t_lock, "LOCKUP", {"slip_accel_before": 1.0}),
            Ev(1.0, "SHIFT_REQUEST", {"from_gear": 1}),
            Ev(1.0, "GEAR_IN", {"gear": 2}),
            Ev(1.199, "LOCKUP"),
            Ev(1.2, "STALL"),
        ]
        _feed(samples, events)
        _feed(samples, events, window=1e-3)
        _feed(samples, events, window=0.3)


# -- randomised streams --------------------------------------------------------------------------------------
def _random_stream(seed: int) -> tuple[list[dict[str, Any]], list[list[Any]], dict[str, Any]]:
    """Samples after each step and the events of each step, as a plant would produce them (events stamped
    at the step's start, inside it, at its end, or one ulp past it; the shift request at the sample time,
    after the step's events), with many events and ties."""
    rng = random.Random(seed)
    dt = rng.choice([1e-3, 1e-3, 5e-4, 2e-3])
    n = rng.randint(50, 2500)
    kw = {"window": rng.choice([1e-3, 0.004, 0.05, 0.3, 1.0]), "torque_threshold": rng.choice([2.0, 30.0])}
    p_ev = rng.choice([0.01, 0.05, 0.2])
    p_sr = rng.choice([0.002, 0.01, p_ev / 2])
    t, diss, gear, va, target = 0.0, 0.0, rng.choice([1, 1, 1, 2]), 0.0, 2
    press = rng.randint(0, n // 3)
    samples, steps = [], []
    for k in range(n):
        t0, nsub = t, 5
        h = dt / nsub
        evs: list[Any] = []
        while rng.random() < p_ev:
            r = rng.random()
            te = (
                t0
                if r < 0.25
                else t0 + nsub * h
                if r < 0.45
                else math.nextafter(t0 + dt, math.inf)
                if r < 0.5
                else t0 + rng.randint(1, nsub) * h
            )
            kind = rng.choice(["LOCKUP", "LOCKUP", "BREAKAWAY", "BREAKAWAY", "GEAR_IN", "STALL", "GEAR_OUT"])
            detail: dict[str, Any] = {}
            if kind == "LOCKUP":
                if rng.random() < 0.9:
                    detail = {"slip_accel_before": rng.choice([-3.0, 40.0, math.nan])}
            elif kind == "GEAR_IN":
                detail = {"gear": target if rng.random() < 0.7 else rng.randint(1, 5)}
                gear = detail["gear"]
            evs.append(Ev(te, kind, detail))
        evs.sort(key=lambda e: e.t)
        t = t0 + dt
        if rng.random() < p_sr:
            g0, d = rng.randint(1, 4), rng.choice([1, 1, -1])
            target = g0 + d
            evs.append(Ev(t, "SHIFT_REQUEST", {"from_gear": g0, "direction": d}))
        if rng.random() < 0.05:
            va = rng.choice([0.0, 1.0, -2.5, 0.5])
        we = rng.choice([150.0, 120.0, 0.0, -0.0, 200.0 * rng.random()]) if rng.random() < 0.3 else 150.0
        held = samples[-1]["T_c"] if samples else 0.0
        tc = rng.choice([0.0, 1.0, 50.0, -40.0]) if rng.random() < 0.2 else held
        samples.append(
            {
                "t": t,
                "omega_e": we,
                "T_c": tc,
                "dissipated": diss,
                "vehicle_accel": va,
                "gear": gear,
                "pedal": 0.3 if k >= press else 0.0,
                "omega_w": rng.choice([0.0, 0.2, 3.0]) if k == press else 1.0,
            }
        )
        diss += rng.random()
        steps.append(evs)
    return samples, steps, kw


@pytest.mark.parametrize("seed", range(300))
def test_tracker_equals_the_batch_reference_on_random_streams(seed):
    samples, steps, kw = _random_stream(seed)
    tracker, rec = ShiftKpiTracker(**kw), KpiRecorder()
    for evs, s in zip(steps, samples, strict=True):
        tracker.on_events(evs)
        tracker.on_sample(s)
        rec.record(s)
    events = [e for evs in steps for e in evs]
    ref = _reference_shift_kpis(rec, events, **kw)
    assert_same_rows(tracker.finish(), ref)
    assert_same_rows(shift_kpis(rec, events, **kw), ref)


# -- contract and memory -------------------------------------------------------------------------------------
def test_feeding_contract_is_checked():
    tr = ShiftKpiTracker()
    tr.on_sample(_sample(0.001))
    with pytest.raises(ValueError, match="increase"):
        tr.on_sample(_sample(0.001))
    assert tr.finish() == tr.rows == []
    with pytest.raises(RuntimeError):
        tr.on_sample(_sample(0.002))
    with pytest.raises(ValueError, match="window"):
        ShiftKpiTracker(window=0.5e-3)


def _cruise(tracker: ShiftKpiTracker, k0: int, n: int) -> None:
    for k in range(k0, k0 + n):
        t = (k + 1) * DT
        tracker._sample(t, 250.0 + (k % 7), 60.0, 1000.0 + k * 1e-6, 0.01 * (k % 3), 3, 0.3, 40.0)


def test_tracker_memory_does_not_grow_while_cruising():
    """200 000 cruising samples (1 ms: 200 s) after a launch and a 1-2 shift: what the tracker holds stays
    under a small constant (the KpiRecorder would hold 60 B a sample, 12 MB here)."""
    tracker = ShiftKpiTracker()
    for k in range(2000):  # launch at 0.1 s, lock-up at 0.6 s, 1-2 request at 1.0 s, gear in at 1.2 s
        t = (k + 1) * DT
        if k == 599:
            tracker.on_events([Ev(t - 0.3 * DT, "LOCKUP", {"slip_accel_before": 5.0})])
        if k == 999:
            tracker.on_events([Ev(t, "SHIFT_REQUEST", {"from_gear": 1, "direction": 1})])
        if k == 1199:
            tracker.on_events([Ev(t - 0.5 * DT, "GEAR_IN", {"gear": 2})])
        if k == 1499:
            tracker.on_events([Ev(t - 0.5 * DT, "LOCKUP", {"slip_accel_before": 7.0})])
        tracker._sample(
            t,
            150.0,
            50.0 if k > 300 else 0.0,
            k * 0.1,
            0.0,
            1 if k < 1200 else 2,
            0.3 if k >= 99 else 0.0,
            0.0 if k < 300 else 5.0,
        )
    tracemalloc.start()
    try:
        _cruise(tracker, 2000, 20_000)
        base = tracemalloc.get_traced_memory()[0]
        _cruise(tracker, 22_000, 200_000)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert grown < 2000, f"{grown} B for 200 000 samples"
    rows = tracker.finish()
    assert [r.name for r in rows] == ["N-1", "1-2"] and all(r.complete for r in rows)


def test_rollback_is_the_largest_backward_travel_from_the_launch_until_the_next_request():
    """omega_w = -2 rad/s for 0.1 s after the pedal press, then forward: with r_w = 0.3 m the car went
    0.3 * 2 * 0.1 = 0.06 m back (trapezoid on the 1 ms samples: exact for a piecewise-constant speed up to
    the two ramp halves, 0.3 * 2 * 1e-3 = 0.6 mm); without the radius the rows carry NaN."""
    samples = []
    for k in range(1, 1201):
        t = k * 1e-3
        w = -2.0 if 0.2 < t <= 0.3 else (3.0 if t > 0.3 else 0.0)
        samples.append(_sample(t, pedal=0.3 if t >= 0.1 else 0.0, omega_w=w, T_c=10.0 if t > 0.15 else 0.0))
    with_radius = ShiftKpiTracker(wheel_radius_m=0.3)
    plain = ShiftKpiTracker()
    for s in samples:
        with_radius.on_sample(s)
        plain.on_sample(s)
    (launch,) = with_radius.finish()
    assert launch.name == "N-1" and launch.rollback_m == pytest.approx(0.06, abs=0.3 * 2.0 * 1e-3)
    assert math.isnan(plain.finish()[0].rollback_m)
    assert "rollback" in format_table([launch]) and "rollback" not in format_table(plain.finish())
