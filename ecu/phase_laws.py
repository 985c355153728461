"""The per-phase laws (Fig. 5): what each phase does with the bearing, engine-speed, clutch-speed and
synchronizer references, and the loops that run only in one phase (C3, C4, the synchronizer PI).

- STANDBY / FAULT: clutch open, engine-speed reference at idle; STANDBY requests gear 1 (launch waits for
  the pedal) and synchronizes towards it. A FAULT entered while ENGAGED keeps the clutch locked instead.
- GO_TO_SLIPPING (5): bearing to the learned kiss point x_c bar (held just outside it until the engine is
  near the new synchronous speed), engine-speed reference towards that speed. A launch with the brake held
  (hill start) takes up the hill-hold torque and waits there until the brake comes off.
- SLIPPING_CLOSING (1): Fig. 6 - clutch-speed loop C3 (eq. 23) giving T_c^ref, torque loop C4 on T_c hat
  (eq. 24) and the inverse nominal characteristic giving x_c^ref; engine-speed reference from the plan.
- ENGAGED (2): bearing to the engaged position (the engine torque hand-over is :mod:`ecu.engine_torque`).
- SLIPPING_OPENING (3): omega_e^ref held, x_c^ref ramps open.
- SYNCHRONIZATION (4): clutch open, new gear requested, PI on the clutch speed along a ramp reference giving
  the synchronizer torque; engine-speed reference towards the new synchronous speed.

Each law maps (constants, this cycle's inputs, the carried :class:`LawState`) to the new LawState: the
references (:class:`Refs`, built anew by every law) and the states of the loops only some phases move
(:class:`SlipLoops`, :class:`SyncLoop`). :func:`on_entry` runs first on the cycle a phase is entered.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from ecu.calibration import Calibration, per_gear
from ecu.derived import Derived
from ecu.driver_demand import drag, full_load
from ecu.estimator import lowpass
from ecu.kiss_point import KissState
from ecu.lookup import clamp, ramp_toward
from ecu.nominal_model import omega_sync
from ecu.phases import PhaseState
from ecu.planning import follow_launch, plan_at_entry
from ecu.references import EngagementPlan, clutch_accel_ff, clutch_torque_ff, engine_speed_ref
from ecu.speed_loops import C3State, clutch_speed_loop, synchro_loop
from ecu.torque_loop import torque_loop
from hilbus.contract.signals import Measurements, Phase


class Refs(NamedTuple):
    """What the phase's law asks of the inner loops and the gearbox this cycle (the next cycle's law starts
    from it)."""

    x_ref: float  #: m, bearing position reference x_c^ref (position loop)
    omega_e_ref: float  #: rad/s, engine-speed reference (C2)
    d_omega_e_ref: float  #: rad/s^2, its slope (C1 feedforward)
    omega_c_ref: float  #: rad/s, clutch-speed reference (C3; the synchronizer's ramp)
    tc_ref: float  #: N*m, T_c^ref (0 outside slipping-closing)
    ts: float  #: N*m, synchronizer torque (0 unless synchronizing)
    gear_request: int  #: gear the gearbox shall be in (sent by the slow task)


class SlipLoops(NamedTuple):
    """Slipping-closing's plan and loop states (C3, eq. 23; C4, eq. 24), and the curve shift C4 uses."""

    plan: EngagementPlan | None  #: the engagement being closed (slipping-closing only)
    omega_c_f: float  #: rad/s, measured clutch speed low-pass filtered (C3 input, slipping-closing)
    c3: C3State  #: C3 integrator and filter
    tc_ref_f: float  #: N*m, T_c^ref through the estimator filter (C4 error)
    i_torque: float  #: m, C4 integrator
    shift: float  #: m, shift of the nominal curve in use (engagement-local kiss information)


class SyncLoop(NamedTuple):
    """The synchronizer PI's state."""

    i_sync: float  #: N*m, integrator
    sync_dir: float  #: +1 / -1, direction the clutch side must go in synchronization


class LawState(NamedTuple):
    """What the phase laws carry from cycle to cycle."""

    refs: Refs
    slip: SlipLoops
    sync: SyncLoop


class CycleInputs(NamedTuple):
    """What the laws see this cycle besides their own state."""

    t: float  #: s, time of this cycle
    m: Measurements  #: measurements, the 10 ms ones as the slow task sampled them
    ph: PhaseState  #: this cycle's phase
    entered: bool  #: the phase was entered this cycle
    tc_hat: float  #: N*m, T_c hat (eq. 24)
    kiss: KissState  #: learned kiss point x_c bar and the estimator bias
    engine_lag: float = 0.0  #: s, the engine's torque-response lag as identified (ecu/engine_lag.py); 0: nominal


def follow_observation(s: LawState, new_shift: float) -> LawState:
    """A new kiss observation: the curve shift (m) uses it at once and the C4 integrator takes the step, so
    x_c^ref stays continuous."""
    sl = s.slip
    return s._replace(slip=sl._replace(shift=new_shift, i_torque=sl.i_torque - (new_shift - sl.shift)))


def on_entry(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Initialisation on the cycle a phase is entered; the plan lives in SLIPPING_CLOSING only."""
    phase, m, r = c.ph.phase, c.m, s.refs
    if phase == Phase.SLIPPING_CLOSING:
        return _enter_slipping_closing(d, c, s)
    slip = s.slip._replace(plan=None)
    if phase == Phase.SLIPPING_OPENING:
        refs = r._replace(x_ref=max(m.x_c, r.x_ref), omega_e_ref=m.omega_e, d_omega_e_ref=0.0)
        return LawState(refs, slip, s.sync)
    if phase == Phase.SYNCHRONIZATION:
        sync_dir = 1.0 if omega_sync(d.cal.model, m.omega_w, c.ph.target_gear) > m.omega_c else -1.0
        return LawState(r._replace(omega_c_ref=m.omega_c), slip, SyncLoop(0.0, sync_dir))
    if phase == Phase.GO_TO_SLIPPING:
        slip = slip._replace(shift=c.kiss.estimate - d.inverse.kiss)
    return LawState(r, slip, s.sync)


def _enter_slipping_closing(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Plan the engagement from the torque already transmitted; C3 and C4 start bumpless."""
    m, kiss, r = c.m, c.kiss, s.refs
    tc0 = max(c.tc_hat - kiss.bias, 0.0)
    # the disc speed jumps when the damper takes up torque: start from the wheel-side speed instead
    omega_c0 = omega_sync(d.cal.model, m.omega_w, m.gear) if m.gear >= 1 else m.omega_c
    plan = plan_at_entry(d.cal, m, c.ph.target_gear, r.d_omega_e_ref, tc0, omega_c0, r.omega_e_ref, c.engine_lag)
    shift = s.slip.shift
    slip = SlipLoops(
        plan, omega_c0, C3State(0.0, 0.0), c.tc_hat - kiss.bias, r.x_ref - d.inverse.position(tc0, shift), shift
    )
    return LawState(r._replace(omega_c_ref=omega_c0), slip, s.sync)


def phase_law(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """The law of this cycle's phase."""
    return _LAWS[c.ph.phase](d, c, s)


def _fault(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """FAULT entered with the clutch locked: the bearing reference stays where it is (the clutch stays
    locked), the engine-speed reference follows the engine; otherwise as STANDBY (clutch open)."""
    if not c.ph.closed:
        return _standby_or_fault(d, c, s)
    refs = s.refs._replace(omega_e_ref=c.m.omega_e, d_omega_e_ref=0.0, tc_ref=0.0, ts=0.0, gear_request=c.m.gear)
    return LawState(refs, s.slip, s.sync)


def _standby_or_fault(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Clutch open, engine towards idle; STANDBY requests (and synchronizes towards) the launch gear."""
    cal, m, r, phase, g_new = d.cal, c.m, s.refs, c.ph.phase, c.ph.target_gear
    dt = cal.cycle.dt
    x_ref = ramp_toward(r.x_ref, c.kiss.estimate + cal.clutch.open_margin, cal.phases.open_rate, dt)
    omega_e_ref, d_omega_e_ref = _engine_ramp(cal, r.omega_e_ref, cal.engine.omega_idle)
    gear_request = g_new if phase == Phase.STANDBY else m.gear
    ts, sync = 0.0, s.sync
    if phase == Phase.STANDBY and m.gear != g_new:
        target_c = omega_sync(cal.model, m.omega_w, g_new)
        sync_dir = 1.0 if target_c > m.omega_c else -1.0
        ts, i_sync = synchro_loop(
            d.synchro_gains,
            sync.i_sync,
            target_c,
            0.0,
            m.omega_c,
            per_gear(cal.model.J_sync, g_new),
            sync_dir,
            cal.synchro_loop.torque_max,
            dt,
        )
        sync = SyncLoop(i_sync, sync_dir)
    refs = Refs(
        x_ref=x_ref,
        omega_e_ref=omega_e_ref,
        d_omega_e_ref=d_omega_e_ref,
        omega_c_ref=r.omega_c_ref,
        tc_ref=0.0,
        ts=ts,
        gear_request=gear_request,
    )
    return LawState(refs, s.slip, sync)


def _go_to_slipping(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Bearing to just outside x_c bar, then (engine near the new synchronous speed) on until torque is seen."""
    cal, m, kiss, r, g_new = d.cal, c.m, c.kiss, s.refs, c.ph.target_gear
    en, pr, dt = cal.engine, cal.phases, cal.cycle.dt
    if c.ph.launch:
        target_e, ready = en.omega_idle, True
    else:
        omega_c_sync = omega_sync(cal.model, m.omega_w, g_new)  # smooth, unlike the disc speed under first torque
        target_e = max(omega_c_sync + per_gear(cal.references.slip_pre, g_new), en.omega_ref_floor)
        slip = m.omega_e - omega_c_sync
        # closes in at slip_ready, or after ready_wait in go-to-slipping at the latest (the clutch takes over the
        # rest of the engine's fall; stretched for a slower engine than the nominal, as the plans are), or where
        # the engine reaches its floor
        slow = max(c.engine_lag / cal.engine_lag.nominal_s, 1.0)
        waited = c.t - c.ph.t_entry >= slow * per_gear(cal.references.ready_wait, g_new)
        ready = 0.0 < slip <= per_gear(cal.references.slip_ready, g_new) or (
            (m.omega_e <= en.omega_ref_floor + 2.0 or waited) and slip > 0.0
        )
    omega_e_ref, d_omega_e_ref = _engine_ramp(cal, r.omega_e_ref, target_e)
    hold = kiss.estimate + pr.hold_margin
    if not ready or r.x_ref > hold:
        x_ref = ramp_toward(r.x_ref, hold, pr.approach_rate, dt)
    elif c.ph.launch and m.brake >= pr.brake_hold and c.tc_hat - kiss.bias >= cal.references.hill_hold_torque:
        x_ref = r.x_ref  # hill start: the clutch stays where it transmits the hill-hold torque until the brake is off
    else:
        # creep on past the estimate until the torque is seen: x_c bar may be wrong
        x_ref = ramp_toward(r.x_ref, kiss.estimate - cal.clutch.engaged_travel, pr.final_rate, dt)
    refs = Refs(
        x_ref=x_ref,
        omega_e_ref=omega_e_ref,
        d_omega_e_ref=d_omega_e_ref,
        omega_c_ref=r.omega_c_ref,
        tc_ref=0.0,
        ts=0.0,
        gear_request=g_new,
    )
    return LawState(refs, s.slip, s.sync)


def _slipping_closing(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Fig. 6: plan feedforward + C3 (eq. 23) -> T_c^ref, C4 (eq. 24) + inverse characteristic -> x_c^ref."""
    r, sl = s.refs, s.slip
    if sl.plan is None:  # the plan is made on entry; without one the clutch is held open
        return _standby_or_fault(d, c, s)
    cal, m, kiss = d.cal, c.m, c.kiss
    cl, en, dt = cal.clutch, cal.engine, cal.cycle.dt
    tp = c.t - c.ph.t_entry
    plan = follow_launch(cal, sl.plan, tp, m.pedal, r.omega_c_ref)
    tc_ff = clutch_torque_ff(plan, tp)
    a_ff = clutch_accel_ff(plan, tp)
    omega_c_f, omega_c_ref, c3, corr = _clutch_speed_loop(d, c, sl, r.omega_c_ref, a_ff)
    # no-kill (eq. 20): no more clutch torque than the engine can give, less as it nears the floor
    tc_lim = max(0.0, full_load(en, m.omega_e) - cal.references.nokill_gain * max(0.0, en.omega_ref_floor - m.omega_e))
    tc_ref = clamp(tc_ff + corr, 0.0, min(cl.torque_ref_max, tc_lim))
    omega_e_ref, d_omega_e_ref = engine_speed_ref(plan, tp, omega_c_ref, a_ff)
    tc_ref_f = lowpass(sl.tc_ref_f, tc_ref, cal.estimator.tau, dt)
    x_ref, i_torque = torque_loop(
        d.torque_gains,
        sl.i_torque,
        tc_ref,
        tc_ref_f,
        c.tc_hat - kiss.bias,
        d.inverse,
        sl.shift,
        cal.torque_loop.limit,
        dt,
    )
    x_ref = clamp(x_ref, kiss.estimate - cl.engaged_travel, kiss.estimate + cl.open_margin)
    refs = Refs(
        x_ref=x_ref,
        omega_e_ref=omega_e_ref,
        d_omega_e_ref=d_omega_e_ref,
        omega_c_ref=omega_c_ref,
        tc_ref=tc_ref,
        ts=0.0,
        gear_request=c.ph.target_gear,
    )
    return LawState(refs, SlipLoops(plan, omega_c_f, c3, tc_ref_f, i_torque, sl.shift), s.sync)


def _clutch_speed_loop(
    d: Derived, c: CycleInputs, sl: SlipLoops, omega_c_ref: float, a_ff: float
) -> tuple[float, float, C3State, float]:
    """C3 (eq. 23) on the filtered clutch speed, its reference moved along the plan's slope a_ff (rad/s^2) and
    pulled gently towards the estimate: (omega_c_f, omega_c_ref, C3 state, T_c^ref correction N*m)."""
    csl, dt = d.cal.clutch_speed_loop, d.cal.cycle.dt
    # filtered clutch speed (started on entry from omega_c0), lead-compensated for the filter lag with the model's slope
    omega_c_f = sl.omega_c_f if c.entered else lowpass(sl.omega_c_f, c.m.omega_c, csl.speed_filter_tau, dt)
    omega_c_est = omega_c_f + csl.speed_filter_tau * a_ff
    omega_c_ref = omega_c_ref + dt * (a_ff + csl.reference_tracking * (omega_c_est - omega_c_ref))
    gains = per_gear(d.clutch_gains, c.ph.target_gear)
    lim = csl.correction_max
    corr, c3 = clutch_speed_loop(gains, sl.c3, omega_c_ref, omega_c_est, -lim, lim, csl.t_f, dt)
    return omega_c_f, omega_c_ref, c3, corr


def _engaged(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Bearing closed to the engaged position; the engine-speed reference follows the engine."""
    cal, m, r = d.cal, c.m, s.refs
    x_ref = ramp_toward(r.x_ref, c.kiss.estimate - cal.clutch.engaged_travel, cal.phases.close_rate, cal.cycle.dt)
    refs = Refs(
        x_ref=x_ref,
        omega_e_ref=m.omega_e,
        d_omega_e_ref=0.0,
        omega_c_ref=r.omega_c_ref,
        tc_ref=0.0,
        ts=0.0,
        gear_request=m.gear,
    )
    return LawState(refs, s.slip, s.sync)


def _slipping_opening(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """x_c^ref ramps open, omega_e^ref held; the old gear stays requested."""
    cal, r = d.cal, s.refs
    x_ref = ramp_toward(r.x_ref, c.kiss.estimate + cal.clutch.open_margin, cal.phases.open_rate, cal.cycle.dt)
    refs = Refs(
        x_ref=x_ref,
        omega_e_ref=r.omega_e_ref,
        d_omega_e_ref=0.0,
        omega_c_ref=r.omega_c_ref,
        tc_ref=0.0,
        ts=0.0,
        gear_request=c.ph.from_gear,
    )
    return LawState(refs, s.slip, s.sync)


def _synchronization(d: Derived, c: CycleInputs, s: LawState) -> LawState:
    """Clutch open, new gear requested; the synchronizer PI follows a ramp to the new synchronous speed."""
    cal, m, r, g_new = d.cal, c.m, s.refs, c.ph.target_gear
    sl, dt = cal.synchro_loop, cal.cycle.dt
    x_ref = ramp_toward(r.x_ref, c.kiss.estimate + cal.clutch.open_margin, cal.phases.open_rate, dt)
    target_c = omega_sync(cal.model, m.omega_w, g_new)
    prev = r.omega_c_ref
    omega_c_ref = ramp_toward(prev, target_c, sl.ramp_rate, dt)
    ts, i_sync = synchro_loop(
        d.synchro_gains,
        s.sync.i_sync,
        omega_c_ref,
        (omega_c_ref - prev) / dt,
        m.omega_c,
        per_gear(cal.model.J_sync, g_new),
        s.sync.sync_dir,
        sl.torque_max,
        dt,
    )
    target_e = max(target_c + per_gear(cal.references.slip_pre, g_new), cal.engine.omega_ref_floor)
    omega_e_ref, d_omega_e_ref = _engine_ramp(cal, r.omega_e_ref, target_e)
    refs = Refs(
        x_ref=x_ref,
        omega_e_ref=omega_e_ref,
        d_omega_e_ref=d_omega_e_ref,
        omega_c_ref=omega_c_ref,
        tc_ref=0.0,
        ts=ts,
        gear_request=g_new,
    )
    return LawState(refs, s.slip, SyncLoop(i_sync, s.sync.sync_dir))


def _engine_ramp(cal: Calibration, omega_ref: float, target: float) -> tuple[float, float]:
    """Engine-speed reference moved towards target at the calibrated rate, and downwards no faster than
    a margin of the engine's own drag allows (clutch open: J_e domega = T_drag), ending in a first-order
    approach (engine_arrive_tau) so that the lagging engine arrives without undershoot: (reference, derivative)."""
    dt = cal.cycle.dt
    r = cal.references
    rate = r.engine_rate
    if target < omega_ref:
        rate = min(rate, -r.drag_use * drag(cal.engine, omega_ref) / cal.model.J_e)
    if r.engine_arrive_tau > 0.0:
        rate = min(rate, abs(target - omega_ref) / r.engine_arrive_tau)
    w = ramp_toward(omega_ref, target, rate, dt)
    return w, (w - omega_ref) / dt


_Law = Callable[[Derived, CycleInputs, LawState], LawState]
_LAWS: dict[Phase, _Law] = {
    Phase.STANDBY: _standby_or_fault,
    Phase.FAULT: _fault,
    Phase.GO_TO_SLIPPING: _go_to_slipping,
    Phase.SLIPPING_CLOSING: _slipping_closing,
    Phase.ENGAGED: _engaged,
    Phase.SLIPPING_OPENING: _slipping_opening,
    Phase.SYNCHRONIZATION: _synchronization,
}
