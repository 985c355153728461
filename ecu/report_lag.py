"""How late the engine controller's torque report is: the ECU identifies it while the clutch is open.

The reported engine torque is the engine controller's estimate, and it may lag the torque the engine delivers
(a filtered torque model). Eq. (24) then reads a rising engine torque as missing clutch torque: a report
τ_r late makes T_c hat low by τ_r·dT_e/dt, about 9 N·m while the engine takes up the driver's torque before
lock-up, and C4 closes the clutch onto a torque that is there already.

With the clutch open, J_e·dω_e/dt *is* the engine's torque, so T_c hat minus its open-clutch bias reads only
the report's error: r = −τ_r·dT_f/dt, where T_f is the report through the estimator's filter. Both sides go
through one more such filter (the slope x from the report alone, the residual r from T_c hat) and a
least-squares fit of r = −τ_r·x over the open-clutch cycles, with forgetting and a prior towards the nominal
value, gives τ_r. The regressor carries the report's noise only and the residual mostly the crank wheel's,
so the fit is not biased by the speed noise that dominates T_c hat.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ecu.calibration import ReportLag


class ReportLagState(NamedTuple):
    """The fit's weighted sums, its two filters and the estimate."""

    sxx: float  #: (N*m/s)^2, sum of x^2
    sxr: float  #: N*m*(N*m/s), sum of x*r
    tau: float  #: s, the current estimate
    t_ff: float  #: N*m, the filtered report through the second filter
    r_f: float  #: N*m, T_c hat minus the bias through the second filter
    open_run: int  #: cycles the clutch has been open without a break


def report_lag_init(c: ReportLag, t_f: float) -> ReportLagState:
    """No data yet: the nominal lag."""
    return ReportLagState(0.0, 0.0, c.nominal_s, t_f, 0.0, 0)


def report_lag_step(
    c: ReportLag, s: ReportLagState, t_f: float, residual: float, clutch_open: bool, tau_f: float, dt: float
) -> ReportLagState:
    """One cycle: ``t_f`` the report through the estimator's filter (N*m), ``residual`` the uncompensated
    T_c hat minus its open-clutch bias (N*m), ``tau_f`` the estimator's filter time constant (s). Only cycles
    after ``settle_s`` of an open clutch are fitted: until then the residual still carries the clutch."""
    k = dt / (tau_f + dt)
    t_ff = s.t_ff + k * (t_f - s.t_ff)
    r_f = s.r_f + k * (residual - s.r_f)
    x = (t_f - t_ff) / tau_f  # slope of t_ff (backward Euler of the same filter)
    run = s.open_run + 1 if clutch_open else 0
    if run * dt < c.settle_s:
        return ReportLagState(s.sxx, s.sxr, s.tau, t_ff, r_f, run)
    lam = math.exp(-dt / c.memory_s)
    sxx, sxr = lam * s.sxx + x * x, lam * s.sxr + x * r_f
    w = c.prior_cycles * c.excitation**2
    tau = (-sxr + w * c.nominal_s) / (sxx + w)
    return ReportLagState(sxx, sxr, min(max(tau, 0.0), c.max_s), t_ff, r_f, run)


def compensated(t_f: float, report: float, tau_r: float, tau_f: float) -> float:
    """The filtered report lead-compensated by tau_r: F(T + tau_r dT/dt) = T_f + tau_r (T - T_f) / tau_f for the
    estimator's filter F = 1/(tau_f s + 1), so eq. (24) compares like with like."""
    return t_f + tau_r * (report - t_f) / tau_f
