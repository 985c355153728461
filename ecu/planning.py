"""Planning of one engagement (slipping-closing) from the calibration and what the ECU measures.

:mod:`ecu.references` holds the plan's mathematics; this module chooses its inputs: the design time, ramp
and lock-up speed for a launch or an upshift (calibration ``[references]``), the nominal inertia and road
load of the gear (eqs. 9-10), and the driver's torque from the pedal map. During a launch the plan keeps
following the pedal (:func:`follow_launch`), so the engine torque at lock-up is the driver's (eq. 21).
"""

from __future__ import annotations

from ecu.calibration import Calibration, per_gear
from ecu.driver_demand import drag, pedal_torque
from ecu.lookup import clamp, interp
from ecu.nominal_model import road_load_at_clutch
from ecu.references import EngagementPlan, clutch_accel_ff, lockup_torque, plan_engagement, replan_launch
from hilbus.contract.signals import Measurements


def plan_at_entry(
    cal: Calibration,
    m: Measurements,
    gear: int,
    d_omega_e: float,
    tc_start: float,
    omega_c0: float,
    omega_e0: float | None = None,
    engine_lag: float = 0.0,
) -> EngagementPlan:
    """The plan made on entering slipping-closing into ``gear``: a launch (gear 1 below launch_speed, rad/s)
    or a shift. d_omega_e: engine-speed reference slope (rad/s^2), tc_start: torque already transmitted
    (N*m), omega_c0: clutch speed to start from (rad/s), engine_lag: the identified torque lag (s).

    An upshift's torque ramp and design time were chosen for an engine of the nominal lag; a slower engine
    (as the ECU identifies it) gets the ramp stretched in proportion, and the design time by as much, so
    the engine can follow the torque the clutch takes."""
    r = cal.references
    J = per_gear(cal.model.J_clutch_side, gear)
    load = road_load_at_clutch(cal.model, m.omega_w, gear)
    launch = gear == 1 and omega_c0 < r.launch_speed
    common = {
        "omega_e": m.omega_e if omega_e0 is None else omega_e0,
        "d_omega_e": d_omega_e,
        "omega_c": omega_c0,
        "tc_start": tc_start,
        "J": J,
        "J_e": cal.model.J_e,
        "load": load,
        "a_end": r.a_end,
        "omega_floor": cal.engine.omega_ref_floor,
        "tc_max": cal.clutch.torque_ref_max,
    }
    te_drv = pedal_torque(cal.engine, m.pedal, max(omega_c0, cal.engine.omega_idle))
    if launch:
        return plan_engagement(
            duration=interp(m.pedal, r.launch_pedal, r.launch_time),
            ramp_time=per_gear(r.torque_ramp_time, gear),
            driver_torque=te_drv,
            lock_speed=interp(m.pedal, r.launch_pedal, r.launch_lock_speed),
            blend_time=r.launch_blend_time,
            blend_margin=r.launch_blend_margin,
            **common,
        )
    ramp = per_gear(r.torque_ramp_time, gear)
    slow = max(engine_lag / cal.engine_lag.nominal_s, 1.0)
    return plan_engagement(
        duration=per_gear(r.engagement_time, gear) + (slow - 1.0) * ramp,
        ramp_time=slow * ramp,
        ramp_rate=r.torque_ramp_rate,
        ramp_margin=r.ramp_margin,
        driver_torque=te_drv,
        torque_share=per_gear(r.upshift_torque_share, gear),
        te_min=r.drag_use * drag(cal.engine, common["omega_e"]),
        tc_floor=per_gear(r.upshift_torque_min, gear),
        **common,
    )


def follow_launch(
    cal: Calibration, plan: EngagementPlan, tp: float, pedal: float, omega_c_ref: float
) -> EngagementPlan:
    """A launch plan at tp s into slipping-closing, updated for the pedal (0..1); other plans unchanged.

    While the torque is still rising the design time and lock-up speed follow the pedal (the clutch may have
    reached its kiss point while the driver was still pressing it down). Throughout, the end torque follows
    the driver's torque at the predicted lock-up speed (from omega_c_ref, rad/s), so the engine torque at
    lock-up is the driver's and ENGAGED has no torque step to hand over.
    """
    if not plan.is_launch:
        return plan
    r, cl, en = cal.references, cal.clutch, cal.engine
    if tp <= plan.ramp_time:
        plan = replan_launch(
            plan,
            interp(pedal, r.launch_pedal, r.launch_time),
            interp(pedal, r.launch_pedal, r.launch_lock_speed),
            cl.torque_ref_max,
        )
    w_lock = omega_c_ref + max(plan.duration - tp, 0.0) * clutch_accel_ff(plan, tp)
    te_drv = pedal_torque(en, pedal, max(w_lock, en.omega_idle))
    return plan._replace(
        tc_end=clamp(lockup_torque(te_drv, plan.J, cal.model.J_e, plan.load, plan.a_end), 0.0, cl.torque_ref_max)
    )
