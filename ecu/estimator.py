"""Clutch torque estimator of eq. (24): T_c hat = T_e - J_e * d(omega_e)/dt with a dirty derivative.

The derivative is the "dirty" (filtered) incremental ratio s/(tau*s + 1) of the measured engine speed.
The measured engine torque passes through the same first-order filter 1/(tau*s + 1), so the estimate is
the true clutch torque seen through that one filter (no transient from filtering only one of the terms).
Discretised by backward Euler at the base cycle.
"""

from __future__ import annotations

from typing import NamedTuple


class EstimatorState(NamedTuple):
    omega_prev: float  #: rad/s, last engine speed sample
    d_omega: float  #: rad/s^2, dirty derivative of omega_e
    torque_f: float  #: N*m, filtered engine torque


def estimator_init(omega_e: float, engine_torque: float) -> EstimatorState:
    """State at rest on the first sample (zero derivative)."""
    return EstimatorState(omega_e, 0.0, engine_torque)


def estimator_step(
    s: EstimatorState, omega_e: float, engine_torque: float, J_e: float, tau: float, dt: float
) -> tuple[EstimatorState, float]:
    """Advance one cycle; returns (state, T_c hat [N*m])."""
    k = 1.0 / (tau + dt)
    d = (tau * s.d_omega + (omega_e - s.omega_prev)) * k
    tf = (tau * s.torque_f + dt * engine_torque) * k
    return EstimatorState(omega_e, d, tf), tf - J_e * d


def lowpass(y: float, u: float, tau: float, dt: float) -> float:
    """The same backward-Euler first-order filter 1/(tau*s+1), for signals filtered alongside T_c hat."""
    return (tau * y + dt * u) / (tau + dt)
