"""The engine torque request T_e^ref: the engine-speed loop (Fig. 6: C1 + C2 + decoupling) in every phase
but ENGAGED, where the request is handed over from its lock-up value to the pedal map, and a FAULT entered
while ENGAGED, where it ramps to zero.

The speed loop starts bumpless on every change of phase (its integrator is set so the request does not
jump). In slipping-closing the decoupling looks ahead along the plan by the engine's identified lag tau (s,
``ecu/engine_lag.py``), and on a slow engine the loop's gains shrink so its crossover stays within
``crossover_lag / tau``.
"""

from __future__ import annotations

from typing import NamedTuple

from ecu.calibration import per_gear
from ecu.clutch_map import nominal_torque
from ecu.derived import Derived
from ecu.driver_demand import drag, full_load, pedal_torque
from ecu.engine_lag import loop_scale
from ecu.lookup import ramp_toward, smoothstep
from ecu.phase_laws import CycleInputs, LawState
from ecu.pi import PiGains, pi_bumpless
from ecu.references import clutch_accel_ff, clutch_torque_ff, slip_ref
from ecu.speed_loops import engine_speed_loop
from hilbus.contract.signals import Phase


class EngineTorqueState(NamedTuple):
    te_ref: float  #: N*m, engine torque request (the command)
    te_lock: float  #: N*m, request at lock-up (start of the ENGAGED hand-over)
    i_engine: float  #: N*m, C2 integrator


def engine_torque(
    d: Derived, c: CycleInputs, law: LawState, e: EngineTorqueState, prev_phase: Phase, tau: float
) -> EngineTorqueState:
    """This cycle's request from the phase law's result ``law``; prev_phase: the phase of the last cycle; tau:
    the engine's torque-response lag (s) as identified."""
    if c.ph.phase == Phase.ENGAGED:
        return _handover(d, c, e, prev_phase)
    if c.ph.phase == Phase.FAULT and c.ph.closed:
        # inputs lost with the clutch locked: no speed loop against the locked driveline; the driver's wish
        # is unknown, so the request ramps to zero at the gear's engaged rate (ENGAGED takes it back over)
        rate = per_gear(d.cal.engine.engaged_torque_rate, max(c.m.gear, 1))
        return e._replace(te_ref=ramp_toward(e.te_ref, 0.0, rate, d.cal.cycle.dt))
    return _speed_loop(d, c, law, e, tau)


def _handover(d: Derived, c: CycleInputs, e: EngineTorqueState, prev_phase: Phase) -> EngineTorqueState:
    """ENGAGED: from the lock-up request to the pedal map along a smoothstep over handover_time (no torque
    step to excite the driveline shuffle), then the pedal map, rate limited."""
    cal, m = d.cal, c.m
    en = cal.engine
    te_lock = e.te_lock
    if c.entered:
        # no-lurch (eq. 21) at the torque level: just before lock-up the clutch side is driven by T_c; with
        # the engine's inertia coupled to it, the same clutch torque needs J_e*|domega_sl/dt| more engine
        # torque, so the request steps by that much (through the rate limit and the engine's own lag)
        te_lock = e.te_ref + (cal.model.J_e * cal.references.a_end if prev_phase == Phase.SLIPPING_CLOSING else 0.0)
    w = smoothstep((c.t - c.ph.t_entry) / en.handover_time)
    te_target = te_lock + w * (pedal_torque(en, m.pedal, m.omega_e) - te_lock)
    te_ref = ramp_toward(e.te_ref, te_target, per_gear(en.engaged_torque_rate, m.gear), cal.cycle.dt)
    return EngineTorqueState(te_ref, te_lock, e.i_engine)


def _speed_loop(d: Derived, c: CycleInputs, law: LawState, e: EngineTorqueState, tau: float) -> EngineTorqueState:
    """C1 + C2 + decoupling on omega_e^ref, within the engine's drag and full-load torque."""
    cal, m, r = d.cal, c.m, law.refs
    en, md = cal.engine, cal.model
    g = per_gear(d.engine_gains, c.ph.target_gear)
    f = loop_scale(cal.engine_lag, tau, g.kp / md.J_e) if c.ph.phase == Phase.SLIPPING_CLOSING else 1.0
    g_e = g if f == 1.0 else PiGains(f * g.kp, f * f * g.ki)
    decouple, d_ff = _decoupling(d, tau, c, law)
    i_engine = e.i_engine
    if c.entered:
        i_engine = pi_bumpless(g_e, e.te_ref, r.omega_e_ref - m.omega_e, decouple + md.J_e * d_ff)
    te_ref, i_engine = engine_speed_loop(
        g_e,
        i_engine,
        r.omega_e_ref,
        d_ff,
        m.omega_e,
        decouple,
        md.J_e,
        drag(en, m.omega_e),
        full_load(en, m.omega_e),
        cal.cycle.dt,
    )
    return EngineTorqueState(te_ref, e.te_lock, i_engine)


def _decoupling(d: Derived, lead: float, c: CycleInputs, law: LawState) -> tuple[float, float]:
    """Decoupling torque (N*m) and C1's feedforward acceleration (rad/s^2): T_c hat and the reference slope.

    In slipping-closing T_c hat lags the clutch torque (estimator filter) and the engine lags its request:
    add the part of the planned torque rise that the estimate does not show yet, and feed the planned engine
    acceleration forward ``lead`` s ahead. In slipping-opening the clutch torque falls as the bearing
    opens: the request follows the nominal curve at the position the bearing reference reaches ``lead`` s
    ahead, so the lagging engine does not flare up once the clutch lets go.
    """
    r = law.refs
    decouple = c.tc_hat
    d_ff = r.d_omega_e_ref
    plan = law.slip.plan
    if c.ph.phase == Phase.SLIPPING_OPENING:
        x_ahead = r.x_ref + d.cal.phases.open_rate * lead
        decouple = min(decouple, nominal_torque(d.cal.clutch, x_ahead, law.slip.shift) + c.kiss.bias)
    if c.ph.phase == Phase.SLIPPING_CLOSING and plan is not None:
        tp = c.t - c.ph.t_entry
        decouple += r.tc_ref + clutch_torque_ff(plan, tp + lead) - clutch_torque_ff(plan, tp) - law.slip.tc_ref_f
        if r.d_omega_e_ref != 0.0 or r.omega_e_ref > plan.omega_floor:
            d_ff = clutch_accel_ff(plan, tp + lead) + slip_ref(plan, tp + lead)[1]
    return decouple, d_ff
