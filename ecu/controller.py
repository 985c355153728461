"""The ECU: one 1 ms base cycle of the gearshift controller (section III of the paper).

``ecu_step`` is the functional core (state in, state out); :class:`Ecu` is the thin shell that keeps
the state between cycles. The ECU sees only :class:`hilbus.contract.signals.Measurements`, as over the bus.

Per phase (Fig. 5):
- STANDBY / FAULT: clutch open, engine-speed loop at idle, gear 1 requested (launch waits for the pedal).
- GO_TO_SLIPPING (5): bearing to the learned kiss point x_c bar (held just outside it until the
  engine is near the new synchronous speed), engine-speed loop towards that speed.
- SLIPPING_CLOSING (1): Fig. 6 - engine-speed loop (C1 + C2 + decoupling with T_c hat), clutch-speed
  loop C3 (eq. 23) giving T_c^ref, torque loop C4 on T_c hat (eq. 24) and the inverse nominal
  characteristic giving x_c^ref, position loop giving the solenoid current.
- ENGAGED (2): bearing to the engaged position, engine torque handed over from its lock-up value (+ J_e*a_end,
  eq. 21) to the pedal map along a smoothstep, then the pedal map (rate limited).
- SLIPPING_OPENING (3): omega_e^ref held, x_c^ref ramps open.
- SYNCHRONIZATION (4): clutch open, new gear requested, PI on clutch speed with a ramp reference
  giving the synchronizer torque, engine-speed loop brings the engine towards the new synchronous speed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from ecu.calibration import N_GEARS, Calibration, load_calibration, per_gear
from ecu.clutch_map import InverseMap
from ecu.driver_demand import drag, full_load, pedal_torque
from ecu.estimator import EstimatorState, estimator_init, estimator_step, lowpass
from ecu.input_monitor import MonitorState, Verdict, monitor_step
from ecu.kiss_point import KissState, kiss_init, kiss_step
from ecu.lookup import clamp, interp, ramp_toward, smoothstep
from ecu.phases import STANDSTILL_SPEED, PhaseInputs, PhaseState, next_phase, phase_init, recovery_phase
from ecu.pi import PiGains, pi_bumpless
from ecu.position_loop import position_loop
from ecu.references import (
    EngagementPlan,
    clutch_accel_ff,
    clutch_torque_ff,
    engine_speed_ref,
    lockup_torque,
    plan_engagement,
    replan_launch,
    slip_ref,
)
from ecu.speed_loops import C3State, clutch_speed_loop, engine_speed_loop, synchro_loop
from ecu.torque_loop import torque_loop
from hilbus.contract.signals import FRESH, Commands, EcuStatus, Fault, InputAges, Measurements, Phase

_RX_TIMEOUT, _E2E_ERROR, _STALL_RISK, _ACTUATOR_SATURATED, _SENSOR_RANGE = (
    int(Fault.RX_TIMEOUT), int(Fault.E2E_ERROR), int(Fault.STALL_RISK), int(Fault.ACTUATOR_SATURATED),
    int(Fault.SENSOR_RANGE))
_FAULTS = tuple(Fault(b) for b in range(2 * max(Fault)))  #: every combination, built once

_ENGINE_LOOP_PHASES = (Phase.STANDBY, Phase.SLIPPING_CLOSING, Phase.SLIPPING_OPENING, Phase.SYNCHRONIZATION,
                       Phase.GO_TO_SLIPPING, Phase.FAULT)


@dataclass(frozen=True, slots=True)
class Derived:
    """Constant quantities derived once from the calibration."""

    cal: Calibration
    inverse: InverseMap
    offset_thr: float                      #: m, nominal (kiss - x) at the kiss-detection threshold
    engine_gains: tuple[PiGains, ...]      #: C2 per gear
    clutch_gains: tuple[PiGains, ...]      #: C3 per gear
    torque_gains: PiGains                  #: C4
    synchro_gains: PiGains


def derive(cal: Calibration) -> Derived:
    inv = InverseMap.from_clutch(cal.clutch)
    es, cs = cal.engine_speed_loop, cal.clutch_speed_loop
    return Derived(
        cal, inv, inv.offset_at(cal.kiss_point.threshold),
        tuple(PiGains(es.kp[i], es.ki[i]) for i in range(N_GEARS)),
        tuple(PiGains(cs.kp[i], cs.ki[i]) for i in range(N_GEARS)),
        PiGains(cal.torque_loop.kp, cal.torque_loop.ki),
        PiGains(cal.synchro_loop.kp, cal.synchro_loop.ki),
    )


class EcuState(NamedTuple):
    k: int                   #: cycle counter (t = k*dt)
    ph: PhaseState
    est: EstimatorState
    kiss: KissState
    shift: float             #: m, shift of the nominal curve in use (engagement-local kiss information)
    i_engine: float          #: N*m, C2 integrator
    c3: C3State              #: C3 integrator and filter
    i_torque: float          #: m, C4 integrator
    tc_ref_f: float          #: N*m, T_c^ref through the estimator filter
    i_pos: float             #: A, position-loop integrator
    i_sync: float            #: N*m, synchronizer-loop integrator
    x_ref: float             #: m
    te_ref: float            #: N*m, engine torque request
    omega_e_ref: float       #: rad/s
    d_omega_e_ref: float     #: rad/s^2
    omega_c_ref: float       #: rad/s
    omega_c_f: float         #: rad/s, measured clutch speed low-pass filtered (C3 input)
    tc_ref: float            #: N*m
    ts: float                #: N*m, synchronizer torque
    plan: EngagementPlan | None
    sync_dir: float          #: +1 / -1, direction the clutch side must go in synchronization
    sat_time: float          #: s, time the position loop has been saturated
    t_c_hat: float           #: N*m
    gear_request: int
    te_lock: float = 0.0     #: N*m, engine torque request at lock-up (start of the ENGAGED hand-over)
    slow_in: tuple = ()      #: (gear, synchro, pedal, shift_request) sampled by the last slow task
    slow_out: tuple = (0.0, 1)  #: (synchronizer torque N*m, gear request) issued by the last slow task
    mon: MonitorState = MonitorState()  #: input monitor (late / lost inputs, recovery)
    cmd: Commands | None = None         #: outputs of the last cycle (held while the inputs are late)
    status: EcuStatus | None = None


def _omega_sync(cal: Calibration, omega_w: float, gear: int) -> float:
    """Clutch speed of a gear at this wheel speed, omega_w*i_g*i_d (rad/s)."""
    return omega_w * per_gear(cal.model.gear_ratios, gear) * cal.model.final_drive


def _road_load_at_clutch(cal: Calibration, omega_w: float, gear: int) -> float:
    md = cal.model
    return (md.road_load_c0 + md.road_load_c2 * omega_w * omega_w) / (per_gear(md.gear_ratios, gear) * md.final_drive)


def ecu_init(cal: Calibration, m: Measurements) -> EcuState:
    """State on the first sample: at rest, clutch held where it is, engine request = what the engine gives."""
    gear = m.gear if 1 <= m.gear <= N_GEARS else 1
    ph = phase_init(1)
    if abs(m.omega_w) >= STANDSTILL_SPEED:  # started (or restarted) with the car moving: resume from what it measures
        ph = recovery_phase(ph, m, PhaseInputs(0.0, m.engine_torque, cal.clutch.kiss_initial, False), cal)
    return EcuState(
        0, ph, estimator_init(m.omega_e, m.engine_torque),
        kiss_init(cal.clutch.kiss_initial, m.x_c), cal.clutch.kiss_initial - InverseMap.from_clutch(cal.clutch).kiss,
        0.0, C3State(0.0, 0.0), 0.0, 0.0, 0.0, 0.0, m.x_c, m.engine_torque, m.omega_e, 0.0, m.omega_c, m.omega_c, 0.0, 0.0,
        None, -1.0, 0.0, 0.0, gear)


def _plan(d: Derived, s: EcuState, m: Measurements, ph: PhaseState, tc_start: float,
          omega_c0: float) -> EngagementPlan:
    cal = d.cal
    r = cal.references
    g = ph.target_gear
    J = per_gear(cal.model.J_clutch_side, g)
    load = _road_load_at_clutch(cal, m.omega_w, g)
    launch = g == 1 and omega_c0 < r.launch_speed
    common = {"omega_e": m.omega_e, "d_omega_e": s.d_omega_e_ref, "omega_c": omega_c0, "tc_start": tc_start, "J": J,
                  "J_e": cal.model.J_e, "load": load, "a_end": r.a_end, "omega_floor": cal.engine.omega_ref_floor,
                  "tc_max": cal.clutch.torque_ref_max}
    te_drv = pedal_torque(cal.engine, m.pedal, max(omega_c0, cal.engine.omega_idle))
    if launch:
        return plan_engagement(duration=interp(m.pedal, r.launch_pedal, r.launch_time),
                               ramp_time=per_gear(r.torque_ramp_time, g), driver_torque=te_drv,
                               lock_speed=interp(m.pedal, r.launch_pedal, r.launch_lock_speed),
                               blend_time=r.launch_blend_time, blend_margin=r.launch_blend_margin, **common)
    return plan_engagement(duration=per_gear(r.engagement_time, g), ramp_time=per_gear(r.torque_ramp_time, g),
                           ramp_rate=r.torque_ramp_rate, ramp_margin=r.ramp_margin, driver_torque=te_drv,
                           **common)


def _held(d: Derived, s: EcuState, mon: MonitorState, dt: float) -> tuple[EcuState, Commands, EcuStatus]:
    """Inputs late but within the fault-tolerant time: every loop and phase clock paused (the phase entry
    time moves with the clock, so references and timeouts do not advance) and the outputs held, except the
    valve current: the position loop's proportional part acts on a stale error, so only its integral part
    (what holds the bearing where it is against the release load) stays. The bearing stops instead of
    running on at its last speed; engine and synchronizer torque requests are held."""
    p = d.cal.position_loop
    ph = s.ph._replace(t_entry=s.ph.t_entry + dt)
    status = dataclasses.replace(s.status, inputs_held=True) if s.status is not None else None
    cmd = dataclasses.replace(s.cmd, solenoid_current=clamp(p.i_null + s.i_pos, p.i_min, p.i_max))
    return s._replace(k=s.k + 1, ph=ph, mon=mon, status=status), cmd, status


def ecu_step(d: Derived, s: EcuState, m: Measurements, ages: InputAges = FRESH,
             e2e_error: bool = False) -> tuple[EcuState, Commands, EcuStatus]:
    """Exactly one base cycle. ``ages``: how old each measurement message's latest value is (from the
    node's receive supervision): late fast inputs hold the outputs, lost ones lead to the safe state
    (Phase.FAULT) and their return to a recovery (``ecu/input_monitor.py``). ``e2e_error``: the node's
    debounced E2E fault, reported in the status."""
    cal = d.cal
    dt = cal.cycle.dt
    md, en, cl, pr = cal.model, cal.engine, cal.clutch, cal.phases
    mon, verdict = monitor_step(s.mon, ages, cal.rx, dt)
    if verdict is Verdict.HELD and s.cmd is not None:
        return _held(d, s, mon, dt)
    lost = verdict is Verdict.LOST
    # slow task (10 ms): the 10 ms signals are sampled here and held in between, as the bus delivers them
    slow_tick = s.k % cal.cycle.slow_every == 0
    slow_in = (m.gear, m.synchro, m.pedal, m.shift_request)
    if not slow_tick and slow_in != s.slow_in:
        slow_in = s.slow_in
        m = Measurements(m.omega_e, m.omega_c, m.omega_w, m.x_c, m.p_a, m.engine_torque, *slow_in)
    k = s.k + 1
    t = k * dt

    # --- estimation: T_c hat (eq. 24) and kiss point
    est, tc_hat = estimator_step(s.est, m.omega_e, m.engine_torque, md.J_e, cal.estimator.tau, dt)
    ph0 = s.ph
    kiss_open = (ph0.phase in (Phase.STANDBY, Phase.SYNCHRONIZATION, Phase.FAULT, Phase.GO_TO_SLIPPING)
                 and m.x_c >= s.kiss.estimate + 0.5 * cl.open_margin and abs(tc_hat - s.kiss.bias) < pr.torque_open)
    kiss, observed = kiss_step(s.kiss, cal.kiss_point, m.x_c, tc_hat, kiss_open,
                               ph0.phase in (Phase.GO_TO_SLIPPING, Phase.SLIPPING_CLOSING),
                               d.offset_thr, cal.estimator.tau, dt)
    shift = s.shift
    i_torque = s.i_torque
    if observed:
        # use this engagement's own observation for the curve shift at once, keeping x_c^ref continuous
        new_shift = kiss.last_obs - d.inverse.kiss
        i_torque -= new_shift - shift
        shift = new_shift
    started = observed or (tc_hat - kiss.bias > 2.0 * cal.kiss_point.threshold)

    # --- phase
    ph = next_phase(ph0, m, PhaseInputs(t, tc_hat, kiss.estimate, started, lost, verdict is Verdict.RECOVERED), cal)
    entered = ph.phase != ph0.phase
    phase = ph.phase
    g_new = ph.target_gear

    x_ref = s.x_ref
    omega_e_ref, d_omega_e_ref = s.omega_e_ref, s.d_omega_e_ref
    omega_c_ref, tc_ref, ts = s.omega_c_ref, 0.0, 0.0
    plan, c3, i_sync, i_pos, sync_dir = s.plan, s.c3, s.i_sync, s.i_pos, s.sync_dir
    tc_ref_f = s.tc_ref_f
    gear_request = s.gear_request
    te_lock = s.te_lock
    omega_c_f = lowpass(s.omega_c_f, m.omega_c, cal.clutch_speed_loop.speed_filter_tau, dt)
    te_max = full_load(en, m.omega_e)
    te_min = drag(en, m.omega_e)
    csl = cal.clutch_speed_loop
    x_open = kiss.estimate + cl.open_margin

    if entered:
        if phase == Phase.SLIPPING_CLOSING:
            tc0 = max(tc_hat - kiss.bias, 0.0)
            # the disc speed jumps when the damper takes up torque: start from the wheel-side speed instead
            omega_c0 = _omega_sync(cal, m.omega_w, m.gear) if m.gear >= 1 else m.omega_c
            plan = _plan(d, s, m, ph, tc0, omega_c0)
            omega_c_ref = omega_c0
            omega_c_f = omega_c0
            c3 = C3State(0.0, 0.0)
            tc_ref_f = tc_hat - kiss.bias
            i_torque = x_ref - d.inverse.position(tc0, shift)
        elif phase == Phase.SLIPPING_OPENING:
            x_ref = max(m.x_c, x_ref)
            i_pos = 0.0
            omega_e_ref, d_omega_e_ref = m.omega_e, 0.0
        elif phase == Phase.SYNCHRONIZATION:
            omega_c_ref = m.omega_c
            sync_dir = 1.0 if _omega_sync(cal, m.omega_w, g_new) > m.omega_c else -1.0
            i_sync = 0.0
        elif phase == Phase.GO_TO_SLIPPING:
            shift = kiss.estimate - d.inverse.kiss
        if phase != Phase.SLIPPING_CLOSING:
            plan = None

    te_ref = s.te_ref
    g_e = d.engine_gains[min(max(g_new, 1), N_GEARS) - 1]
    engine_loop = phase in _ENGINE_LOOP_PHASES

    # --- references per phase
    if phase == Phase.SLIPPING_CLOSING and plan is not None:
        tp = t - ph.t_entry
        if plan.is_launch and tp <= plan.ramp_time:
            # launch: while the torque is still rising the plan follows the pedal (the clutch may have
            # reached its kiss point while the driver was still pressing it down)
            r = cal.references
            plan = replan_launch(plan, interp(m.pedal, r.launch_pedal, r.launch_time),
                                 interp(m.pedal, r.launch_pedal, r.launch_lock_speed), cl.torque_ref_max)
        if plan.is_launch:
            # launch: the end torque follows the driver's torque at the predicted lock-up speed, so the
            # engine torque at lock-up is the driver's (no torque step for ENGAGED to hand over)
            w_lock = omega_c_ref + max(plan.duration - tp, 0.0) * clutch_accel_ff(plan, tp)
            te_drv = pedal_torque(en, m.pedal, max(w_lock, en.omega_idle))
            plan = plan._replace(tc_end=clamp(lockup_torque(te_drv, plan.J, md.J_e, plan.load, plan.a_end), 0.0,
                                              cl.torque_ref_max))
        tc_ff = clutch_torque_ff(plan, tp)
        a_ff = clutch_accel_ff(plan, tp)
        # filtered clutch speed, lead-compensated for the filter lag with the model's slope
        omega_c_est = omega_c_f + csl.speed_filter_tau * a_ff
        omega_c_ref += dt * (a_ff + csl.reference_tracking * (omega_c_est - omega_c_ref))
        corr, c3 = clutch_speed_loop(d.clutch_gains[min(max(g_new, 1), N_GEARS) - 1], c3, omega_c_ref, omega_c_est,
                                     -csl.correction_max, csl.correction_max, csl.t_f, dt)
        tc_lim = max(0.0, te_max - cal.references.nokill_gain * max(0.0, en.omega_ref_floor - m.omega_e))
        tc_ref = clamp(tc_ff + corr, 0.0, min(cl.torque_ref_max, tc_lim))
        omega_e_ref, d_omega_e_ref = engine_speed_ref(plan, tp, omega_c_ref, a_ff)
        tc_ref_f = lowpass(tc_ref_f, tc_ref, cal.estimator.tau, dt)
        x_ref, i_torque = torque_loop(d.torque_gains, i_torque, tc_ref, tc_ref_f, tc_hat - kiss.bias, d.inverse,
                                      shift, cal.torque_loop.limit, dt)
        x_ref = clamp(x_ref, kiss.estimate - cl.engaged_travel, x_open)
        gear_request = g_new
    elif phase == Phase.ENGAGED:
        x_ref = ramp_toward(x_ref, kiss.estimate - cl.engaged_travel, pr.close_rate, dt)
        if entered:
            # no-lurch (eq. 21) at the torque level: just before lock-up the clutch side is driven by T_c; with
            # the engine's inertia coupled to it, the same clutch torque needs J_e*|domega_sl/dt| more engine
            # torque, so the request steps by that much (through the rate limit and the engine's own lag)
            te_lock = s.te_ref + (md.J_e * cal.references.a_end if s.ph.phase == Phase.SLIPPING_CLOSING else 0.0)
        # hand the engine torque over from its lock-up value to the pedal map along a smoothstep (no torque
        # step to excite the driveline shuffle), then follow the pedal map rate-limited
        w = smoothstep((t - ph.t_entry) / en.handover_time)
        te_target = te_lock + w * (pedal_torque(en, m.pedal, m.omega_e) - te_lock)
        te_ref = ramp_toward(te_ref, te_target, per_gear(en.engaged_torque_rate, m.gear), dt)
        omega_e_ref, d_omega_e_ref = m.omega_e, 0.0
        gear_request = m.gear
    elif phase == Phase.SLIPPING_OPENING:
        x_ref = ramp_toward(x_ref, x_open, pr.open_rate, dt)
        d_omega_e_ref = 0.0
        gear_request = ph.from_gear
    elif phase == Phase.SYNCHRONIZATION:
        x_ref = ramp_toward(x_ref, x_open, pr.open_rate, dt)
        target_c = _omega_sync(cal, m.omega_w, g_new)
        prev = omega_c_ref
        omega_c_ref = ramp_toward(omega_c_ref, target_c, cal.synchro_loop.ramp_rate, dt)
        ts, i_sync = synchro_loop(d.synchro_gains, i_sync, omega_c_ref, (omega_c_ref - prev) / dt, m.omega_c,
                                  per_gear(md.J_sync, g_new), sync_dir, cal.synchro_loop.torque_max, dt)
        target_e = max(target_c + per_gear(cal.references.slip_pre, g_new), en.omega_ref_floor)
        omega_e_ref, d_omega_e_ref = _engine_ramp(cal, omega_e_ref, target_e)
        gear_request = g_new
    elif phase == Phase.GO_TO_SLIPPING:
        if ph.launch:
            target_e, ready = en.omega_idle, True
        else:
            omega_c_sync = _omega_sync(cal, m.omega_w, g_new)  # smooth, unlike the disc speed under first torque
            target_e = max(omega_c_sync + per_gear(cal.references.slip_pre, g_new), en.omega_ref_floor)
            slip = m.omega_e - omega_c_sync
            ready = 0.0 < slip <= per_gear(cal.references.slip_ready, g_new) or (
                m.omega_e <= en.omega_ref_floor + 2.0 and slip > 0.0)
        omega_e_ref, d_omega_e_ref = _engine_ramp(cal, omega_e_ref, target_e)
        hold = kiss.estimate + pr.hold_margin
        if not ready or x_ref > hold:
            x_ref = ramp_toward(x_ref, hold, pr.approach_rate, dt)
        else:
            # creep on past the estimate until the torque is seen: x_c bar may be wrong
            x_ref = ramp_toward(x_ref, kiss.estimate - cl.engaged_travel, pr.final_rate, dt)
        gear_request = g_new
    elif phase == Phase.FAULT and ph.closed:
        # inputs lost with the clutch locked: it stays where it is (x_ref held), the engine is no longer
        # speed-controlled against the locked driveline, and its torque request ramps to zero at the
        # engaged rate (the driver's wish is unknown); the recovery finds the clutch locked -> ENGAGED
        engine_loop = False
        te_ref = ramp_toward(te_ref, 0.0, per_gear(en.engaged_torque_rate, max(m.gear, 1)), dt)
        omega_e_ref, d_omega_e_ref = m.omega_e, 0.0
        gear_request = m.gear
    else:  # STANDBY, FAULT
        x_ref = ramp_toward(x_ref, x_open, pr.open_rate, dt)
        omega_e_ref, d_omega_e_ref = _engine_ramp(cal, omega_e_ref, en.omega_idle)
        gear_request = g_new if phase == Phase.STANDBY else m.gear
        if phase == Phase.STANDBY and m.gear != g_new:
            target_c = _omega_sync(cal, m.omega_w, g_new)
            sync_dir = 1.0 if target_c > m.omega_c else -1.0
            ts, i_sync = synchro_loop(d.synchro_gains, i_sync, target_c, 0.0, m.omega_c, per_gear(md.J_sync, g_new),
                                      sync_dir, cal.synchro_loop.torque_max, dt)

    # --- engine torque: speed loop (bumpless on every change of phase or reference law)
    i_engine = s.i_engine
    if engine_loop:
        decouple = tc_hat
        d_ff = d_omega_e_ref
        if phase == Phase.SLIPPING_CLOSING and plan is not None:
            # T_c hat lags the clutch torque (estimator filter) and the engine lags its request: add the part
            # of the planned torque rise that the estimate does not show yet, and feed the planned engine
            # acceleration forward that far ahead (C1)
            tp = t - ph.t_entry
            lead = en.decoupling_lead
            decouple += tc_ref + clutch_torque_ff(plan, tp + lead) - clutch_torque_ff(plan, tp) - tc_ref_f
            if d_omega_e_ref != 0.0 or omega_e_ref > plan.omega_floor:
                d_ff = clutch_accel_ff(plan, tp + lead) + slip_ref(plan, tp + lead)[1]
        err = omega_e_ref - m.omega_e
        if entered:
            i_engine = pi_bumpless(g_e, s.te_ref, err, decouple + md.J_e * d_ff)
        te_ref, i_engine = engine_speed_loop(g_e, i_engine, omega_e_ref, d_ff, m.omega_e, decouple,
                                             md.J_e, te_min, te_max, dt)

    # --- position loop
    cur, i_pos, sat = position_loop(cal.position_loop, i_pos, x_ref, (x_ref - s.x_ref) / dt, m.x_c, dt)
    sat_time = s.sat_time + dt if sat and phase != Phase.ENGAGED else 0.0
    if phase == Phase.FAULT and verdict is Verdict.LOST:
        # safe state on lost inputs: without fresh feedback a loop would integrate on stale values, so an
        # open clutch is opened open-loop and the engine left to its own idle governor; a locked one is
        # held by the position loop's integral current (as while held)
        if ages.clutch_loop > cal.rx.hold_after:
            if ph.closed:
                cur, i_pos = clamp(cal.position_loop.i_null + s.i_pos, cal.position_loop.i_min,
                                   cal.position_loop.i_max), s.i_pos
            else:
                cur, i_pos, sat_time = cal.rx.open_current, 0.0, 0.0
        if ages.speeds > cal.rx.hold_after and not ph.closed:
            te_ref = 0.0

    # the fault bits as a plain int (an IntFlag operation costs ~1 µs; this runs every cycle), one Fault at the end
    bits = int(ph.timeout) | (_RX_TIMEOUT if lost else 0) | (_E2E_ERROR if e2e_error else 0)
    if m.omega_e < en.omega_min:
        bits |= _STALL_RISK
    if sat_time >= cal.position_loop.saturation_time:
        bits |= _ACTUATOR_SATURATED
    if not (math.isfinite(m.omega_e) and math.isfinite(m.omega_c) and math.isfinite(m.x_c)) or m.x_c < -0.01:
        bits |= _SENSOR_RANGE
    faults = _FAULTS[bits] if bits < len(_FAULTS) else Fault(bits)

    slow_out = (ts, gear_request) if slow_tick else s.slow_out
    cmd = Commands(cur, te_ref, slow_out[0], slow_out[1])
    status = EcuStatus(phase, g_new, tc_hat, kiss.estimate, faults, mon.episodes, False)
    new = EcuState(k, ph, est, kiss, shift, i_engine, c3, i_torque, tc_ref_f, i_pos, i_sync, x_ref, te_ref,
                   omega_e_ref, d_omega_e_ref, omega_c_ref, omega_c_f, tc_ref, ts, plan, sync_dir, sat_time, tc_hat,
                   gear_request, te_lock, slow_in, slow_out, mon, cmd, status)
    return new, cmd, status


def _engine_ramp(cal: Calibration, omega_ref: float, target: float) -> tuple[float, float]:
    """Engine-speed reference moved towards target at the calibrated rate, and downwards no faster than
    a margin of the engine's own drag allows (clutch open: J_e domega = T_drag): (reference, derivative)."""
    dt = cal.cycle.dt
    rate = cal.references.engine_rate
    if target < omega_ref:
        rate = min(rate, -cal.references.drag_use * drag(cal.engine, omega_ref) / cal.model.J_e)
    w = ramp_toward(omega_ref, target, rate, dt)
    return w, (w - omega_ref) / dt


class Ecu:
    """The ECU shell: ``commands, status = ecu.step(m)`` runs exactly one 1 ms base cycle."""

    def __init__(self, calibration: Calibration) -> None:
        self.calibration = calibration
        self._d = derive(calibration)
        self._s: EcuState | None = None
        self._status: EcuStatus | None = None

    @classmethod
    def create(cls, calibration: Calibration | str | Path | None = None) -> Ecu:
        """ECU with the packaged calibration, a TOML path, or a Calibration object."""
        if isinstance(calibration, Calibration):
            return cls(calibration)
        return cls(load_calibration(calibration))

    @property
    def state(self) -> EcuState | None:
        return self._s

    def step(self, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False) -> tuple[Commands, EcuStatus]:
        """One 1 ms cycle on ``m``; ``ages`` and ``e2e_error`` from the node's receive supervision."""
        if self._s is None:
            self._s = ecu_init(self.calibration, m)
        self._s, cmd, status = ecu_step(self._d, self._s, m, ages, e2e_error)
        self._status = status
        return cmd, status

    def signals(self) -> dict[str, Any]:
        """Internal signals of the last cycle (SI units)."""
        s = self._s
        if s is None:
            return {}
        return {
            "t": s.k * self.calibration.cycle.dt,
            "phase": int(s.ph.phase),
            "target_gear": s.ph.target_gear,
            "omega_e_ref": s.omega_e_ref,
            "d_omega_e_ref": s.d_omega_e_ref,
            "omega_c_ref": s.omega_c_ref,
            "T_c_ref": s.tc_ref,
            "x_c_ref": s.x_ref,
            "T_e_ref": s.te_ref,
            "T_s": s.ts,
            "T_c_hat": s.t_c_hat,
            "T_c_bias": s.kiss.bias,
            "kiss_estimate": s.kiss.estimate,
            "kiss_observations": s.kiss.n_obs,
            "kiss_last_observation": s.kiss.last_obs,
            "curve_shift": s.shift,
            "i_engine": s.i_engine,
            "i_clutch": s.c3.integ,
            "i_torque": s.i_torque,
            "i_position": s.i_pos,
            "i_synchro": s.i_sync,
            "faults": int(self._status.faults) if self._status is not None else 0,
            "fault_episodes": s.mon.episodes,
            "held_cycles": s.mon.held_cycles,
        }
