"""Speed loops: engine speed (C1 + C2 + decoupling, Fig. 6), clutch speed C3 (eq. 23), synchronizer PI."""

from __future__ import annotations

from typing import NamedTuple

from ecu.estimator import lowpass
from ecu.pi import PiGains, pi_step


def engine_speed_loop(
    g: PiGains,
    integ: float,
    omega_ref: float,
    d_omega_ref: float,
    omega_e: float,
    t_c_hat: float,
    J_e: float,
    t_min: float,
    t_max: float,
    dt: float,
) -> tuple[float, float]:
    """Engine torque request: decoupling T_c hat + C1 = J_e*domega_ref (inversion of eq. 8) + PI C2.

    d_omega_ref is the feedforward acceleration (it may look ahead of omega_ref by the engine's lag).

    Returns (T_e^ref saturated to [t_min, t_max], integrator).
    """
    return pi_step(g, integ, omega_ref - omega_e, dt, t_c_hat + J_e * d_omega_ref, t_min, t_max)


class C3State(NamedTuple):
    integ: float  #: N*m, PI integrator
    filt: float  #: N*m, output of the 1/(1 + t_f s) filter


def clutch_speed_loop(
    g: PiGains, s: C3State, omega_c_ref: float, omega_c: float, u_min: float, u_max: float, t_f: float, dt: float
) -> tuple[float, C3State]:
    """C3 of eq. (23): (K_P3 + K_I3/s)/(1 + t_f s) on the clutch-speed error; T_c^ref correction (N*m)."""
    u, integ = pi_step(g, s.integ, omega_c_ref - omega_c, dt, 0.0, u_min, u_max)
    filt = lowpass(s.filt, u, t_f, dt) if t_f > 0.0 else u
    return filt, C3State(integ, filt)


def synchro_loop(
    g: PiGains,
    integ: float,
    omega_ref: float,
    d_omega_ref: float,
    omega_c: float,
    J_sync: float,
    direction: float,
    t_max: float,
    dt: float,
) -> tuple[float, float]:
    """Synchronizer torque magnitude from a PI on the clutch speed following a ramp reference.

    direction = +1 when the clutch side must speed up (downshift), -1 when it must slow down
    (upshift); the synchronizer can only push towards the new gear's speed, hence the [0, t_max] range.
    """
    err = direction * (omega_ref - omega_c)
    return pi_step(g, integ, err, dt, J_sync * abs(d_omega_ref), 0.0, t_max)
