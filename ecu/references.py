"""Speed and torque references of slipping-closing: no-lurch (eq. 21) and no-kill (eq. 20) by design.

At the start of slipping-closing an engagement is planned over a design time T:
- the clutch-torque feedforward rises smoothly from the torque already transmitted to a target;
- the clutch-speed reference integrates that torque through the nominal clutch-side model (9)-(10)
  (the controller also pulls it gently towards the measured clutch speed, so model errors in the
  vehicle's load or inertia do not turn into clutch torque);
- the slip reference is a quintic from the slip and slip slope at the start to zero slip with slope
  -a_end and zero curvature at T, then a line of slope -a_end, so the slip speed and its derivative arrive at zero
  together (|d(omega_sl)/dt| = a_end at lock-up, eq. 21) and the slip crosses zero for sure;
- the engine-speed reference is the clutch-speed reference plus the slip reference, never below the
  no-kill floor (eq. 20).
Upshift: the torque target is the driver's demand, made consistent with the engaged model (7) so that
neither the engine torque nor the vehicle acceleration jumps at lock-up. Launch (gear 1 from rest): the
torque target brings the car to a pedal-dependent lock-up speed at the design time (bounds E_d).
"""

from __future__ import annotations

from typing import NamedTuple


class EngagementPlan(NamedTuple):
    duration: float      #: s, design time T
    slip0: float         #: rad/s, slip speed at the start
    dslip0: float        #: rad/s^2, slip slope at the start
    a_end: float         #: rad/s^2, slip slope magnitude at T (no-lurch)
    omega_floor: float   #: rad/s, no-kill floor of the engine reference
    tc_start: float      #: N*m, clutch-torque feedforward at the start
    tc_target: float     #: N*m, clutch-torque feedforward after the ramp
    ramp_time: float     #: s
    load: float          #: N*m, nominal road load at the clutch
    J: float             #: kg*m^2, clutch-side inertia of the gear


def _smoothstep(s: float) -> float:
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


def plan_engagement(omega_e: float, d_omega_e: float, omega_c: float, tc_start: float, duration: float,
                    ramp_time: float, J: float, J_e: float, load: float, a_end: float, omega_floor: float,
                    driver_torque: float, lock_speed: float | None = None, tc_max: float = 1e9,
                    ramp_rate: float = 0.0, ramp_margin: float = 0.0) -> EngagementPlan:
    """Plan one engagement over the design time `duration`.

    Upshift: the torque target is the driver's torque (N*m at the engine) made consistent with the
    engaged model (7): after lock-up T_c = T_e - J_e*a with a = (T_e - load)/(J + J_e), so neither
    the engine torque nor the vehicle acceleration jumps there. The torque ramp lasts at least
    ramp_time and is no steeper than ramp_rate (N*m/s); the design time is stretched so that at least
    ramp_margin of it is left after the ramp.
    Launch (lock_speed given): the torque target brings the car to lock_speed at the design time,
    which bounds the launch's E_d (about J*lock_speed*slip/2).
    """
    ramp_time = min(ramp_time, 0.9 * duration)
    if lock_speed is not None:
        # smoothstep ramp: int_0^T T_ff dt = tc_start*T + (target - tc_start)*(T - ramp/2)
        tc_target = tc_start + (J * (lock_speed - omega_c) + load * duration - tc_start * duration) / (
            duration - 0.5 * ramp_time)
    else:
        tc_target = driver_torque - J_e * (driver_torque - load) / (J + J_e)
    tc_target = min(max(tc_target, 0.25 * abs(load) + 5.0), tc_max)
    if lock_speed is None and ramp_rate > 0.0:
        ramp_time = max(ramp_time, abs(tc_target - tc_start) / ramp_rate)
        duration = max(duration, ramp_time + ramp_margin)
    slip0 = omega_e - omega_c
    dslip0 = d_omega_e - (tc_start - load) / J
    if slip0 > 0.0:  # keep the curve from undershooting zero before T
        dslip0 = min(max(dslip0, -1.5 * slip0 / duration), 0.0)
    return EngagementPlan(duration, slip0, dslip0, a_end, omega_floor, tc_start, tc_target, ramp_time, load, J)


def clutch_torque_ff(p: EngagementPlan, t: float) -> float:
    """Clutch-torque feedforward at time t since the start of slipping-closing (N*m)."""
    return p.tc_start + (p.tc_target - p.tc_start) * _smoothstep(t / p.ramp_time)


def clutch_accel_ff(p: EngagementPlan, t: float) -> float:
    """Clutch-speed slope of the nominal model (9)-(10) under the feedforward torque (rad/s^2)."""
    return (clutch_torque_ff(p, t) - p.load) / p.J


def slip_ref(p: EngagementPlan, t: float) -> tuple[float, float]:
    """Slip-speed reference and its derivative (rad/s, rad/s^2).

    Quintic on [0, T] from (slip0, dslip0, 0) to (0, -a_end, 0) (value, slope, curvature): zero
    curvature at lock-up means the engine torque is steady there, so its response lag does not
    disturb the lock-up. Beyond T, a line of slope -a_end.
    """
    T = p.duration
    if t >= T:
        return -p.a_end * (t - T), -p.a_end
    s = t / T
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    s5 = s4 * s
    h0 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5
    h1 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5
    h4 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5
    dh0 = -30.0 * s2 + 60.0 * s3 - 30.0 * s4
    dh1 = 1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4
    dh4 = -12.0 * s2 + 28.0 * s3 - 15.0 * s4
    v0, v1 = p.dslip0, -p.a_end
    return p.slip0 * h0 + T * (v0 * h1 + v1 * h4), p.slip0 * dh0 / T + v0 * dh1 + v1 * dh4


def engine_speed_ref(p: EngagementPlan, t: float, omega_c_ref: float, d_omega_c_ref: float) -> tuple[float, float]:
    """Engine-speed reference = clutch-speed reference + slip reference, never below the no-kill floor."""
    sl, dsl = slip_ref(p, t)
    w = omega_c_ref + sl
    if w < p.omega_floor:
        return p.omega_floor, 0.0
    return w, d_omega_c_ref + dsl
