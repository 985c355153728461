"""Clutch torque estimator of eq. (24): T_c hat = T_e - J_e * d(omega_e)/dt with a dirty derivative.

The derivative is the "dirty" (filtered) incremental ratio s/(tau*s + 1) of the measured engine speed.
The measured engine torque passes through the same first-order filter 1/(tau*s + 1), so the estimate is
the true clutch torque seen through that one filter (no transient from filtering only one of the terms).
Discretised by backward Euler over the time h between the two samples, not an assumed base cycle: on a
realtime host the ECU may compute once after a stall of several cycles (a speed change of 6 ms over a
1 ms step would read as six times the deceleration, and as clutch torque), or see the same sample twice.
"""

from __future__ import annotations

from typing import NamedTuple

from ecu.report_lag import compensated


class EstimatorState(NamedTuple):
    omega_prev: float  #: rad/s, last engine speed sample
    d_omega: float  #: rad/s^2, dirty derivative of omega_e
    torque_f: float  #: N*m, filtered engine torque
    lag: float = 0.0  #: s, how long before the last call the sample last used was taken


def estimator_init(omega_e: float, engine_torque: float) -> EstimatorState:
    """State at rest on the first sample (zero derivative)."""
    return EstimatorState(omega_e, 0.0, engine_torque)


def sample_interval(s: EstimatorState, age: float, elapsed_s: float) -> float:
    """Time [s] from the sample last used to the one of this call, ``age`` s old, ``elapsed_s`` after the
    last call; about 0 when no new sample came (the same one, grown older by ``elapsed_s``)."""
    return s.lag + elapsed_s - age


def estimator_step(
    s: EstimatorState,
    omega_e: float,
    engine_torque: float,
    J_e: float,
    tau: float,
    h: float,
    age: float = 0.0,
    report_lag: float = 0.0,
) -> tuple[EstimatorState, float]:
    """Advance to a sample taken ``h`` s after the last one and ``age`` s before now; returns (state,
    T_c hat [N*m]). ``h`` <= 0 (no new sample): the state is kept, only its lag grows. ``report_lag``: how
    late the torque report is (s, ``ecu/report_lag.py``); the filtered report is lead-compensated by it."""
    if h > 0.0:
        k = 1.0 / (tau + h)
        d = (tau * s.d_omega + (omega_e - s.omega_prev)) * k
        tf = (tau * s.torque_f + h * engine_torque) * k
        s = EstimatorState(omega_e, d, tf, age)
    else:
        s = s._replace(lag=age)
    return s, compensated(s.torque_f, engine_torque, report_lag, tau) - J_e * s.d_omega


def lowpass(y: float, u: float, tau: float, dt: float) -> float:
    """The same backward-Euler first-order filter 1/(tau*s+1), for signals filtered alongside T_c hat."""
    return (tau * y + dt * u) / (tau + dt)
