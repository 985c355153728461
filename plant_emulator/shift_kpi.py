"""One gearshift's KPI row (paper Table I; the definitions are in :mod:`plant_emulator.kpi`), the paper's own
figures, and the printed comparison table."""

from __future__ import annotations

import math
from dataclasses import dataclass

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

    name: str  #: "N-1", "1-2", ...
    to_gear: int
    t_request: float  #: s
    t_gear_in: float  #: s
    t_torque: float  #: s
    t_lockup: float  #: s
    E_d: float  #: J
    dt_engagement: float  #: s
    dt_shift: float  #: s
    slip_accel_lockup: float  #: rad/s^2 (magnitude)
    omega_e_min: float  #: rad/s
    jerk_peak: float  #: m/s^3
    stall: bool
    breakaways: int = 0  #: BREAKAWAY events between torque transmission and the final lock-up
    reached: bool = True  #: False: a shift the scenario plans that was never requested (the run ended first)
    rollback_m: float = math.nan  #: m, largest backward travel from the start (launch: pedal press) to the next request

    @property
    def complete(self) -> bool:
        return math.isfinite(self.t_lockup)

    @property
    def dt_gear_in(self) -> float:
        """The strict engagement time [s]: new gear in (launch: pedal press) -> final lock-up; the headline
        reading of Table I's dt (the paper does not define it). NaN where the shift did not complete."""
        return self.t_lockup - self.t_gear_in

    @property
    def status(self) -> str:
        """``complete``, or why not, from what the plant saw: ``not reached`` (planned by the scenario, never
        requested), ``stalled``, ``gear not in``, ``no clutch torque`` (the gear is in, the clutch never
        transmitted), ``no lock-up`` (it slipped to the end of its window: the next request or the end of
        the run)."""
        if self.complete:
            return "complete"
        if not self.reached:
            return "not reached"
        if self.stall:
            return "stalled"
        if not math.isfinite(self.t_gear_in):
            return "gear not in"
        return "no clutch torque" if not math.isfinite(self.t_torque) else "no lock-up"


#: the unit of each ShiftKpi field and of the derived columns in the KPI files ("" for counts, flags, names)
KPI_UNITS: dict[str, str] = {
    "name": "",
    "to_gear": "",
    "t_request": "s",
    "t_gear_in": "s",
    "t_torque": "s",
    "t_lockup": "s",
    "E_d": "J",
    "dt_engagement": "s",
    "dt_shift": "s",
    "slip_accel_lockup": "rad/s^2",
    "omega_e_min": "rad/s",
    "jerk_peak": "m/s^3",
    "stall": "",
    "breakaways": "",
    "reached": "",
    "dt_gear_in": "s",
    "status": "",
    "rollback_m": "m",
}


def with_unreached(rows: list[ShiftKpi], planned: list[tuple[str, int]]) -> list[ShiftKpi]:
    """``rows`` plus a ``not reached`` row for every planned shift (name, to_gear), in plan order, that has
    no row: a run that ended (or faulted) before the driver asked for it still shows it."""
    names = [r.name for r in rows]
    out = list(rows)
    for name, to_gear in planned:
        if name in names:
            names.remove(name)
            continue
        nan = math.nan
        out.append(ShiftKpi(name, to_gear, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, False, 0, False))
    return out


def unfinished(rows: list[ShiftKpi]) -> list[ShiftKpi]:
    """The shifts that did not complete: in a run over the whole scenario, each counts against it (a run
    cut short on purpose, or stopped, is judged by nobody: its table still says where each shift got)."""
    return [r for r in rows if not r.complete]


def unfinished_line(rows: list[ShiftKpi]) -> str:
    """One line naming the shifts that did not complete and why."""
    return ", ".join(f"{r.name} {r.status}" for r in rows)


DT_READINGS = (
    "dt ours: new gear in (launch: pedal press) -> lock-up, the headline; "
    "shift t: shift request -> lock-up; from Tc: first clutch torque -> lock-up"
)


def format_table(rows: list[ShiftKpi], title: str = "") -> str:
    """The Table I comparison as printed by the bench (engineering units only here), Table I's dt in the
    strict reading with the whole-shift and first-torque readings beside it (:data:`DT_READINGS`); a
    ``breaks`` column (break-aways before the final lock-up) only when some shift had one, a ``rollback``
    column only when the rows carry it (a run on a grade or with the brake), a ``status`` column only when
    some shift did not complete."""
    lines = []
    brk = any(r.breakaways for r in rows)
    bad = any(not r.complete for r in rows)
    back = any(math.isfinite(r.rollback_m) for r in rows)
    if title:
        lines.append(title)
    hdr = (
        f"{'shift':<6}{'E_d paper':>10}{'E_d ours':>10}{'dt paper':>10}{'dt ours':>9}{'shift t':>9}{'from Tc':>9}"
        f"{'|dw_sl| paper':>14}{'|dw_sl| ours':>13}{'min w_e':>9}{'jerk':>8}{'stall':>7}"
    )
    units = (
        f"{'':<6}{'[J]':>10}{'[J]':>10}{'[s]':>10}{'[s]':>9}{'[s]':>9}{'[s]':>9}{'[rad/s2]':>14}{'[rad/s2]':>13}"
        f"{'[rpm]':>9}{'[m/s3]':>8}{'':>7}"
    )
    if brk:
        hdr, units = hdr + f"{'breaks':>8}", units + f"{'':>8}"
    if back:
        hdr, units = hdr + f"{'rollback':>10}", units + f"{'[m]':>10}"
    if bad:
        hdr, units = hdr + "  status", units
    lines += [hdr, units]
    for r in rows:
        pe, pdt, pacc = PAPER_TABLE_I.get(r.name, (math.nan, math.nan, math.nan))
        lines.append(
            f"{r.name:<6}{pe:>10.0f}{r.E_d:>10.0f}{pdt:>10.2f}{r.dt_gear_in:>9.3f}{r.dt_shift:>9.3f}"
            f"{r.dt_engagement:>9.3f}{pacc:>14.1f}{r.slip_accel_lockup:>13.1f}{r.omega_e_min * 30.0 / math.pi:>9.0f}"
            f"{r.jerk_peak:>8.1f}{('yes' if r.stall else 'no'):>7}"
            + (f"{r.breakaways:>8d}" if brk else "")
            + (f"{r.rollback_m:>10.3f}" if back else "")
            + (f"  {r.status}" if bad else "")
        )
    lines.append(DT_READINGS)
    return "\n".join(lines)
