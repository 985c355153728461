"""Speed and torque references of slipping-closing: no-lurch (eq. 21) and no-kill (eq. 20) by design.

At the start of slipping-closing an engagement is planned over a design time T:
- the clutch-torque feedforward rises smoothly from the torque already transmitted to a target;
- the clutch-speed reference integrates that torque through the nominal clutch-side model (9)-(10)
  (the controller also pulls it gently towards the measured clutch speed, so model errors in the
  vehicle's load or inertia do not turn into clutch torque);
- the slip reference is a quintic from the slip and slip slope at the start to zero slip with slope
  -a_end and zero curvature at T, then a line of slope -a_end. The no-lurch condition (eq. 21) wants the slip
  and its derivative at zero together; the reference lands with a small calibrated slope instead
  (|d(omega_sl)/dt| = a_end = 15 rad/s^2 at lock-up, a tenth of the paper's figures), because a slip that
  approaches zero with zero slope never crosses it and the clutch would not lock in bounded time;
- the engine-speed reference is the clutch-speed reference plus the slip reference, never below the
  no-kill floor (eq. 20).
Upshift: the torque target is the driver's demand, made consistent with the engaged model (7) so that
neither the engine torque nor the vehicle acceleration jumps at lock-up. Launch (gear 1 from rest): the
torque target brings the car to a pedal-dependent lock-up speed at the design time (bounds E_d), and over
the last part of the engagement the torque blends to the value at which the engine torque at lock-up is the
driver's torque (:func:`lockup_torque`), so the engaged phase has (almost) nothing left to hand over.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ecu.lookup import smoothstep


class EngagementPlan(NamedTuple):
    duration: float  #: s, design time T
    slip0: float  #: rad/s, slip speed at the start
    dslip0: float  #: rad/s^2, slip slope at the start
    a_end: float  #: rad/s^2, slip slope magnitude at T (no-lurch)
    omega_floor: float  #: rad/s, no-kill floor of the engine reference
    tc_start: float  #: N*m, clutch-torque feedforward at the start
    tc_target: float  #: N*m, clutch-torque feedforward after the ramp
    ramp_time: float  #: s
    load: float  #: N*m, nominal road load at the clutch
    J: float  #: kg*m^2, clutch-side inertia of the gear
    tc_end: float = math.nan  #: N*m, feedforward at T (launch: consistent with the driver's torque); nan = tc_target
    blend_time: float = 0.0  #: s, the feedforward blends from tc_target to tc_end over the last blend_time before T
    omega_c0: float = math.nan  #: rad/s, clutch speed at the start (launch re-planning)
    blend_margin: float = 0.0  #: s, the blend to tc_end is complete this long before T

    @property
    def is_launch(self) -> bool:
        """Planned as a launch (lock-up speed target and a blend to the lock-up torque)."""
        return not math.isnan(self.tc_end)


def lockup_torque(driver_torque: float, J: float, J_e: float, load: float, a_end: float) -> float:
    """Clutch torque (N*m) at which the engine torque at lock-up equals driver_torque.

    Just before lock-up T_e = T_c + J_e*(domega_c - a_end) with J*domega_c = T_c - load (models 8-10), so
    T_c = (J*T_e + J_e*load + J_e*J*a_end)/(J + J_e); the engaged phase then starts at the driver's torque.
    """
    return (J * driver_torque + J_e * load + J_e * J * a_end) / (J + J_e)


def plan_engagement(
    omega_e: float,
    d_omega_e: float,
    omega_c: float,
    tc_start: float,
    duration: float,
    ramp_time: float,
    J: float,
    J_e: float,
    load: float,
    a_end: float,
    omega_floor: float,
    driver_torque: float,
    lock_speed: float | None = None,
    tc_max: float = 1e9,
    ramp_rate: float = 0.0,
    ramp_margin: float = 0.0,
    blend_time: float = 0.0,
    blend_margin: float = 0.0,
    torque_share: float = 1.0,
    te_min: float = -math.inf,
    tc_floor: float = 0.0,
) -> EngagementPlan:
    """Plan one engagement over the design time `duration`.

    Upshift: the torque target is the driver's torque (N*m at the engine) made consistent with the
    engaged model (7): after lock-up T_c = T_e - J_e*a with a = (T_e - load)/(J + J_e), so neither
    the engine torque nor the vehicle acceleration jumps there. The torque ramp lasts at least
    ramp_time and is no steeper than ramp_rate (N*m/s); the design time is stretched so that at least
    ramp_margin of it is left after the ramp. torque_share (0..1] scales the upshift target: the clutch then
    carries only that share while it slips (E_d ~ torque x slip) and ENGAGED hands the rest over. te_min (N*m,
    the least engine torque the plan may count on: a share of the drag torque) stretches an upshift's design time
    until the engine can follow the slip reference with the planned clutch torque (:func:`feasible_duration`);
    tc_floor (N*m) is the least torque an upshift's plan carries (at low pedal the driver's alone would pull the
    engine down slowly; ENGAGED hands the excess back).
    Launch (lock_speed given): the torque target brings the car to lock_speed at the design time,
    which bounds the launch's E_d (about J*lock_speed*slip/2); over blend_time, ending blend_margin before T,
    the torque blends to tc_end = lockup_torque(driver_torque) (the caller may update tc_end as the driver's
    torque moves), so it is steady again at lock-up (the engine tracks a steady clutch acceleration there).
    """
    ramp_time = min(ramp_time, 0.9 * duration)
    tc_end = math.nan
    if lock_speed is not None:
        blend_time = min(blend_time, max(duration - ramp_time - blend_margin, 0.0))
        tc_end = min(max(lockup_torque(driver_torque, J, J_e, load, a_end), 0.0), tc_max)
        tc_target = _launch_target(
            tc_start, omega_c, lock_speed, duration, ramp_time, blend_time, blend_margin, tc_end, J, load
        )
    else:
        blend_time = blend_margin = 0.0
        tc_target = max(torque_share * (driver_torque - J_e * (driver_torque - load) / (J + J_e)), tc_floor)
    tc_target = min(max(tc_target, 0.25 * abs(load) + 5.0), tc_max)
    if lock_speed is None and ramp_rate > 0.0:
        ramp_time = max(ramp_time, abs(tc_target - tc_start) / ramp_rate)
        duration = max(duration, ramp_time + ramp_margin)
    slip0 = omega_e - omega_c
    if lock_speed is None:
        duration = max(duration, feasible_duration(slip0, tc_target, te_min, J, J_e, load))
    dslip0 = d_omega_e - (tc_start - load) / J
    if slip0 > 0.0:  # keep the curve from undershooting zero before T
        dslip0 = min(max(dslip0, -1.5 * slip0 / duration), 0.0)
    return EngagementPlan(
        duration,
        slip0,
        dslip0,
        a_end,
        omega_floor,
        tc_start,
        tc_target,
        ramp_time,
        load,
        J,
        tc_end,
        blend_time,
        omega_c,
        blend_margin,
    )


#: max |d h0/ds| of the quintic's value blend h0 (at s = 1/2): the slip reference falls at most this * slip0 / T
QUINTIC_PEAK_SLOPE = 1.875


def feasible_duration(slip0: float, tc: float, te_min: float, J: float, J_e: float, load: float) -> float:
    """Shortest design time (s) over which the engine can follow the slip reference from slip0 (rad/s).

    The engine falls at most (te_min - tc)/J_e (model 8) while the clutch side rises at (tc - load)/J (9)-(10),
    so the slip can fall at (tc - load)/J + (tc - te_min)/J_e; the quintic asks for up to 1.875*slip0/T. A plan
    faster than that saturates the engine at its drag, the slip leaves its reference and locks with a lurch.
    """
    fall = (tc - load) / J + (tc - te_min) / J_e
    if slip0 <= 0.0 or not math.isfinite(fall) or fall <= 0.0:
        return 0.0
    return QUINTIC_PEAK_SLOPE * slip0 / fall


def _launch_target(
    tc_start: float,
    omega_c0: float,
    lock_speed: float,
    T: float,
    ramp: float,
    blend: float,
    margin: float,
    tc_end: float,
    J: float,
    load: float,
) -> float:
    """Plateau torque (N*m) that brings the nominal clutch side (9)-(10) from omega_c0 to lock_speed at T.

    With smoothstep ramps: int_0^T T_ff dt = tc_start*T + (target - tc_start)*(T - ramp/2)
    + (tc_end - target)*(blend/2 + margin).
    """
    tail = 0.5 * blend + margin if blend > 0.0 else 0.0
    return (J * (lock_speed - omega_c0) + load * T - tc_start * T + tc_start * (T - 0.5 * ramp) - tail * tc_end) / (
        T - 0.5 * ramp - tail
    )


def replan_launch(p: EngagementPlan, duration: float, lock_speed: float, tc_max: float = 1e9) -> EngagementPlan:
    """The same launch with a new design time and lock-up speed (the pedal moved while the torque was rising).

    Start values (slip, slip slope, torque, clutch speed) are kept; the plateau torque is solved again so the
    nominal clutch speed still reaches lock_speed at the new design time.
    """
    blend = min(p.blend_time, max(duration - p.ramp_time - p.blend_margin, 0.0))
    tc_target = _launch_target(
        p.tc_start, p.omega_c0, lock_speed, duration, p.ramp_time, blend, p.blend_margin, p.tc_end, p.J, p.load
    )
    tc_target = min(max(tc_target, 0.25 * abs(p.load) + 5.0), tc_max)
    return p._replace(duration=duration, tc_target=tc_target, blend_time=blend)


def clutch_torque_ff(p: EngagementPlan, t: float) -> float:
    """Clutch-torque feedforward at time t since the start of slipping-closing (N*m)."""
    tc = p.tc_start + (p.tc_target - p.tc_start) * smoothstep(t / p.ramp_time)
    if p.blend_time > 0.0 and not math.isnan(p.tc_end):
        t0 = p.duration - p.blend_margin - p.blend_time
        tc += (p.tc_end - p.tc_target) * smoothstep((t - t0) / p.blend_time)
    return tc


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
