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
- ``slip_accel_lockup`` = |d omega_sl/dt| just before lock-up, from the LOCKUP event (model derivative);
- ``omega_e_min`` over [t_request, t_lockup + window]; ``stall`` = a STALL event happened during the shift;
- ``jerk_peak`` = max |d a_vehicle/dt| over (t_lockup, min(t_lockup + window, next shift request)] (m/s^3),
  unfiltered: a_vehicle is the plant's true r_w*d(omega_w)/dt (the model's derivative at each 1 ms sample,
  tyre without slip), differenced between consecutive samples. The 1 s window covers two to three periods of
  the 1st-gear shuffle, so it sees the lock-up itself, the driveline oscillation it excites and the ECU's
  engine-torque hand-over after it; nothing is smoothed away.
Nothing here reads the ECU.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

#: Table I of the paper (E_d [J], dt [s], |domega_sl/dt(t-)| [rad/s^2]) for N-1, 1-2, 2-3, 3-4, 4-5.
PAPER_TABLE_I: dict[str, tuple[float, float, float]] = {
    "N-1": (8600.0, 2.62, 87.1),
    "1-2": (4757.0, 0.89, 170.6),
    "2-3": (1328.0, 0.77, 172.2),
    "3-4": (576.0, 0.78, 90.7),
    "4-5": (117.0, 0.51, 58.6),
}


@dataclass(frozen=True, slots=True)
class ShiftKpi:
    """KPIs of one gearshift (SI units); NaN where the shift did not complete."""

    name: str                  #: "N-1", "1-2", ...
    to_gear: int
    t_request: float           #: s
    t_gear_in: float           #: s
    t_torque: float            #: s
    t_lockup: float            #: s
    E_d: float                 #: J
    dt_engagement: float       #: s
    dt_shift: float            #: s
    slip_accel_lockup: float   #: rad/s^2 (magnitude)
    omega_e_min: float         #: rad/s
    jerk_peak: float           #: m/s^3
    stall: bool
    breakaways: int = 0        #: BREAKAWAY events between torque transmission and the final lock-up

    @property
    def complete(self) -> bool:
        return math.isfinite(self.t_lockup)


class KpiRecorder:
    """Collects the few true signals the KPIs need, one call per bus cycle (after ``plant.step``).

    Packed float64/int arrays (60 bytes a cycle, exact values), not Python lists of objects."""

    FIELDS = ("t", "omega_e", "T_c", "dissipated", "vehicle_accel", "gear", "pedal", "omega_w")

    def __init__(self) -> None:
        self.t = array("d")
        self.omega_e = array("d")
        self.T_c = array("d")
        self.dissipated = array("d")
        self.vehicle_accel = array("d")
        self.gear = array("i")
        self.pedal = array("d")
        self.omega_w = array("d")

    def record(self, truth: dict[str, Any]) -> None:
        self.t.append(truth["t"])
        self.omega_e.append(truth["omega_e"])
        self.T_c.append(truth["T_c"])
        self.dissipated.append(truth["dissipated"])
        self.vehicle_accel.append(truth["vehicle_accel"])
        self.gear.append(truth["gear"])
        self.pedal.append(truth["pedal"])
        self.omega_w.append(truth["omega_w"])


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


def shift_kpis(rec: KpiRecorder, events: Iterable[Any], torque_threshold: float = 2.0,
               window: float = 1.0, pedal_on: float = 0.01) -> list[ShiftKpi]:
    """KPIs of every shift found in the recording: the launch from rest, then each upshift request."""
    events = list(events)
    ts = rec.t
    if not ts:
        return []
    lockups = [e for e in events if e.kind == "LOCKUP"]
    breakaways = [e.t for e in events if e.kind == "BREAKAWAY"]
    stalls = [e.t for e in events if e.kind == "STALL"]
    starts: list[tuple[str, int, float, float]] = []   # (name, to_gear, t_request, t_gear_in)
    # launch: the pedal is pressed with the car at rest in 1st
    for i, p in enumerate(rec.pedal):
        if p > pedal_on:
            if rec.gear[i] == 1 and abs(rec.omega_w[i]) < 0.5:
                starts.append(("N-1", 1, ts[i], ts[i]))
            break
    for e in events:
        if e.kind != "SHIFT_REQUEST":
            continue
        g0 = int(e.detail.get("from_gear", 0))
        g1 = g0 + int(e.detail.get("direction", 1))
        gin = next((x.t for x in events if x.kind == "GEAR_IN" and x.t >= e.t and x.detail.get("gear") == g1),
                   math.nan)
        starts.append((f"{g0}-{g1}", g1, e.t, gin))
    out = []
    for n, (name, g1, t_req, t_in) in enumerate(starts):
        t_next = starts[n + 1][2] if n + 1 < len(starts) else math.inf
        t_tq = t_lk = acc = math.nan
        n_break = 0
        if math.isfinite(t_in):
            i0 = _index_at(ts, t_in)
            for i in range(i0, len(ts)):
                if ts[i] >= t_next:
                    break
                if abs(rec.T_c[i]) > torque_threshold:
                    t_tq = ts[i]
                    break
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
            i_end = min(_index_at(ts, min(t_lk + window, t_next)), len(ts) - 1)
            jerk = 0.0
            for i in range(i_lk + 1, i_end + 1):
                h = ts[i] - ts[i - 1]
                if h > 0:
                    jerk = max(jerk, abs(rec.vehicle_accel[i] - rec.vehicle_accel[i - 1]) / h)
            t_win_end = t_lk + window
        else:
            t_win_end = t_next if math.isfinite(t_next) else ts[-1]
        i_a = _index_at(ts, t_req)
        i_b = min(_index_at(ts, min(t_win_end, t_next)), len(ts) - 1)
        w_min = min(rec.omega_e[i_a:i_b + 1]) if i_b >= i_a else math.nan
        stall = any(t_req <= s <= max(t_win_end, t_req) for s in stalls)
        out.append(
            ShiftKpi(name, g1, t_req, t_in, t_tq, t_lk, e_d, dte, dts, acc, w_min, jerk, stall, n_break))
    return out


def format_table(rows: list[ShiftKpi], title: str = "") -> str:
    """The Table I comparison as printed by the bench (engineering units only here); a ``breaks`` column
    (break-aways before the final lock-up) only when some shift had one."""
    lines = []
    brk = any(r.breakaways for r in rows)
    if title:
        lines.append(title)
    hdr = (f"{'shift':<6}{'E_d paper':>10}{'E_d ours':>10}{'dt paper':>10}{'dt ours':>9}{'shift t':>9}"
           f"{'|dw_sl| paper':>14}{'|dw_sl| ours':>13}{'min w_e':>9}{'jerk':>8}{'stall':>7}")
    units = (f"{'':<6}{'[J]':>10}{'[J]':>10}{'[s]':>10}{'[s]':>9}{'[s]':>9}{'[rad/s2]':>14}{'[rad/s2]':>13}"
             f"{'[rpm]':>9}{'[m/s3]':>8}{'':>7}")
    if brk:
        hdr, units = hdr + f"{'breaks':>8}", units + f"{'':>8}"
    lines += [hdr, units]
    for r in rows:
        pe, pdt, pacc = PAPER_TABLE_I.get(r.name, (math.nan, math.nan, math.nan))
        lines.append(
            f"{r.name:<6}{pe:>10.0f}{r.E_d:>10.0f}{pdt:>10.2f}{r.dt_engagement:>9.3f}{r.dt_shift:>9.3f}"
            f"{pacc:>14.1f}{r.slip_accel_lockup:>13.1f}{r.omega_e_min * 30.0 / math.pi:>9.0f}"
            f"{r.jerk_peak:>8.1f}{('yes' if r.stall else 'no'):>7}" + (f"{r.breakaways:>8d}" if brk else ""))
    return "\n".join(lines)
