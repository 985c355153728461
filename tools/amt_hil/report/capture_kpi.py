"""The per-shift KPIs of Table I as far as the bus carries them, from a decoded capture's 1 ms samples and
ECU_Status frames (:mod:`amt_hil.report.capture_read`), as :class:`plant_emulator.shift_kpi.ShiftKpi` rows.

The plant's definitions (:mod:`plant_emulator.kpi`) are followed where the bus has the signal; where it has
not, the row holds an estimate or NaN (:data:`KPI_SOURCES` says which, for the report):

- shift request: the driver's ``ShiftRequest`` turning non-zero (launch: the first ``AccelPedal`` above the
  plant's pedal-on level with 1st in and the wheels at rest), both on the 10 ms ``PLANT_Driver``;
- new gear in: ``GearEngaged`` reaching the target gear (10 ms ``PLANT_Gearbox``; launch: the request);
- lock-up t̄: the start of the last stretch of at least :data:`LOCK_HOLD_S` in the shift's window in which
  the measured slip ω_e - ω_c stays within one speed resolution step of the DBC (the plant's true lock-up
  keeps both speeds equal, so their quantized values differ by less than that); earlier stretches that
  broke away count as break-aways;
- E_d: ∫ (ω_e - ω_c)·T̂_c dt with the ECU's clutch-torque estimate (ECU_Status, 10 ms, held) for the
  true T_c the bus does not carry; first torque: the first |T̂_c| above the plant's threshold;
- |dω_sl/dt(t̄⁻)|: the least-squares slope of the measured slip over the :data:`SLOPE_S` before t̄;
- jerk, stall and rollback need the plant's true vehicle acceleration, its events and its wheel radius:
  not on the bus, NaN (stall: no).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from plant_emulator.kpi import ShiftKpiTracker
from plant_emulator.shift_kpi import ShiftKpi

LOCK_HOLD_S = 0.05  #: a lock-up holds at least this long on the bus (shorter: the slip only crossed zero) [s]
SLOPE_S = 0.02  #: the slip slope before t̄ is fitted over this span: 20 samples at 1 ms [s]
AT_REST_RAD_S = 0.5  #: the plant's launch condition on the wheel speed (plant_emulator.kpi) [rad/s]
_PLANT = ShiftKpiTracker()  #: the plant's KPI settings: torque threshold, pedal-on level, after-lock-up window

#: KPI field -> how a capture gives it ("bus": from the bus signals at the DBC's resolution; "estimate":
#: from an ECU estimate or a fit; "not on the bus")
KPI_SOURCES: dict[str, str] = {
    "t_request": "bus (10 ms PLANT_Driver)",
    "t_gear_in": "bus (10 ms PLANT_Gearbox)",
    "t_lockup": "bus (slip within one resolution step for 50 ms; about 1 ms)",
    "dt_gear_in": "bus",
    "dt_shift": "bus",
    "omega_e_min": "bus (0.125 rpm)",
    "E_d": "estimate: ∫ω_sl·T̂_c dt with the ECU's T̂_c (10 ms) for the true T_c",
    "dt_engagement": "estimate: from the first |T̂_c| above 2 N·m",
    "slip_accel_lockup": "estimate: slope of the quantized slip over the 20 ms before t̄",
    "jerk_peak": "not on the bus (the true vehicle acceleration)",
    "stall": "not on the bus (the plant's STALL event; see min ω_e)",
    "rollback_m": "not on the bus (needs the wheel radius)",
}


def requests(s: dict[str, np.ndarray]) -> list[tuple[str, int, float]]:
    """(name, to_gear, t_request) of every shift the capture shows, the launch first."""
    out: list[tuple[str, int, float]] = []
    pressed = np.flatnonzero(s["pedal"] > _PLANT.pedal_on)
    if len(pressed):
        i = pressed[0]
        if s["gear"][i] == 1 and abs(s["omega_w"][i]) < AT_REST_RAD_S:
            out.append(("N-1", 1, float(s["t_s"][i])))
    shift = s["shift"]
    edges = np.flatnonzero((shift != 0) & (np.concatenate(([0.0], shift[:-1])) == 0))
    for i in edges:
        g = round(s["gear"][i])
        to = g + round(shift[i])
        out.append((f"{g}-{to}", to, float(s["t_s"][i])))
    return sorted(out, key=lambda r: r[2])


def lock_runs(t: np.ndarray, slip: np.ndarray, tol: float, hold_s: float = LOCK_HOLD_S) -> list[int]:
    """Start indices of the stretches with |slip| <= tol lasting at least ``hold_s``."""
    inside = np.abs(slip) <= tol
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(np.int8), [0]))))
    starts, ends = edges[0::2], edges[1::2] - 1
    return [int(a) for a, b in zip(starts, ends, strict=True) if t[b] - t[a] >= hold_s - 1e-9]


def _first(t: np.ndarray, mask: np.ndarray, t0: float, t1: float) -> float:
    idx = np.flatnonzero(mask & (t >= t0) & (t < t1))
    return float(t[idx[0]]) if len(idx) else math.nan


def _held(status: dict[str, np.ndarray], t: np.ndarray, key: str) -> np.ndarray:
    """An ECU_Status signal held at the sample times (0 before the first frame)."""
    if not len(status["t_s"]):
        return np.zeros_like(t)
    i = np.searchsorted(status["t_s"], t, side="right") - 1
    return np.where(i >= 0, status[key][np.maximum(i, 0)], 0.0)


def dissipated(t: np.ndarray, slip: np.ndarray, torque: np.ndarray, t0: float, t1: float) -> float:
    """Σ slip·torque·Δt over the samples in [t0, t1) (left rectangles on the sample grid) [J]."""
    m = (t >= t0) & (t < t1)
    dt = np.diff(t, append=t[-1])
    return float(np.sum(slip[m] * torque[m] * dt[m]))


def slope_before(t: np.ndarray, y: np.ndarray, t1: float, span: float = SLOPE_S) -> float:
    """Least-squares slope of y over the samples in [t1 - span, t1) [unit/s]."""
    m = (t >= t1 - span - 1e-9) & (t < t1)
    if np.count_nonzero(m) < 2:
        return math.nan
    return float(np.polyfit(t[m], y[m], 1)[0])


def _shift(
    name: str, to: int, t_req: float, t_next: float, s: dict[str, np.ndarray], tc_hat: np.ndarray, tol: float
) -> ShiftKpi:
    t, slip = s["t_s"], s["omega_e"] - s["omega_c"]
    t_in = t_req if name == "N-1" else _first(t, s["gear"] == to, t_req, t_next)
    t_tq = _first(t, np.abs(tc_hat) > _PLANT.torque_threshold, t_in, t_next) if math.isfinite(t_in) else math.nan
    win = np.flatnonzero((t >= t_tq) & (t < t_next)) if math.isfinite(t_tq) else np.array([], dtype=int)
    runs = lock_runs(t[win], slip[win], tol) if len(win) else []
    t_lock = float(t[win[runs[-1]]]) if runs else math.nan
    e_d = dissipated(t, slip, tc_hat, t_in, t_lock) if runs else math.nan
    acc = abs(slope_before(t, slip, t_lock)) if runs else math.nan
    t_end = min(t_lock + _PLANT.window, t_next) if runs else t_next
    sel = (t >= t_req) & (t <= t_end)
    w_min = float(np.min(s["omega_e"][sel])) if np.any(sel) else math.nan
    nan = math.nan
    return ShiftKpi(
        name, to, t_req, t_in, t_tq, t_lock, e_d, t_lock - t_tq, t_lock - t_req, acc, w_min, nan, False,
        max(len(runs) - 1, 0), True, nan,
    )  # fmt: skip


def capture_kpis(s: dict[str, np.ndarray], status: dict[str, np.ndarray], slip_tol: float) -> list[ShiftKpi]:
    """One row per shift the capture shows (a shift's window closes at the next request)."""
    reqs = requests(s)
    tc_hat = _held(status, s["t_s"], "T_c_hat")
    nexts: Sequence[float] = [r[2] for r in reqs[1:]] + [math.inf]
    return [_shift(n, to, t0, t1, s, tc_hat, slip_tol) for (n, to, t0), t1 in zip(reqs, nexts, strict=True)]
