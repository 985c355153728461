"""Operating-phase state machine of Fig. 5 (plus STANDBY for launch and FAULT as the safe state).

1 slipping-closing -> 2 engaged (slip ~ 0, held) -> 3 slipping-opening (driver's shift request)
-> 4 synchronization (clutch open) -> 5 go-to-slipping (new gear in) -> 1 (torque transmission
starts). Launch: 0 standby -> 5 -> 1 in gear 1. Every transition is on measured conditions, with
hysteresis or a dwell; a phase that overruns its bounded time raises Fault.PHASE_TIMEOUT and goes to
FAULT (clutch open, engine at idle), which is left to STANDBY once the driver lifts off.

Missing inputs (the input monitor's RX_TIMEOUT) also lead to FAULT (entered from ENGAGED, the clutch stays
locked and the engine torque request ramps down); once the inputs are back for the
recovery time the ECU resumes from what it measures (:func:`recovery_phase`), with no pedal lift needed.
The same choice puts an ECU that starts (or restarts) with the car already moving into the right phase.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, TypedDict, Unpack

from ecu.calibration import Calibration, Phases
from ecu.nominal_model import omega_sync
from hilbus.contract.signals import N_GEARS, Fault, Measurements, Phase, Synchro


class PhaseState(NamedTuple):
    phase: Phase
    t_entry: float  #: s, time the phase was entered
    target_gear: int  #: gear of the current/next engagement
    from_gear: int  #: gear before the current shift
    dwell: float  #: s, time the debounced exit condition has held
    shift_armed: bool  #: the driver's request went back to 0 since the last shift
    launch: bool  #: current engagement is a launch from rest (gear 1)
    timeout: Fault  #: latched PHASE_TIMEOUT bit
    closed: bool = False  #: FAULT entered with the clutch locked (from ENGAGED): it stays locked


class PhaseInputs(NamedTuple):
    """ECU quantities the transitions need besides the measurements."""

    t: float  #: s
    t_c_hat: float  #: N*m, estimated clutch torque (eq. 24)
    kiss: float  #: m, kiss-point estimate
    torque_started: bool  #: the clutch started to transmit torque (estimator / kiss learning)
    inputs_lost: bool = False  #: the input monitor's RX_TIMEOUT (inputs lost past the fault-tolerant time) -> FAULT
    recovered: bool = False  #: the input monitor cleared RX_TIMEOUT this cycle: resume from the measurements
    locked: bool = False  #: the slip window shows a locked clutch (ecu/lock_detect.py)
    no_torque: bool = False  #: the slipping-opening window shows no clutch torque (ecu/open_detect.py)


STANDSTILL_SPEED = 1.0  #: rad/s, wheel speed below which the car counts as standing (start-up, recovery)


def _recovery_gear(m: Measurements, cal: Calibration) -> int:
    """Gear to engage when the car is found moving in neutral: the highest whose synchronous engine speed
    is above the lowest planned engine speed + 50 %, else 1st."""
    for gear in range(N_GEARS, 0, -1):
        if omega_sync(cal.model, m.omega_w, gear) >= 1.5 * cal.engine.omega_ref_floor:
            return gear
    return 1


def recovery_phase(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """Phase to resume in from what the ECU measures: at a standstill STANDBY (gear 1, launch); moving with
    a gear in and the clutch locked ENGAGED; moving with a gear in otherwise GO_TO_SLIPPING (then
    SLIPPING_CLOSING re-engages); moving in neutral SYNCHRONIZATION towards a gear that suits the speed."""
    t, p = u.t, cal.phases
    if abs(m.omega_w) < STANDSTILL_SPEED:
        return _enter(s, Phase.STANDBY, t, target_gear=1, from_gear=m.gear, launch=True, timeout=Fault.NONE)
    if 1 <= m.gear <= N_GEARS and m.synchro == Synchro.IN_GEAR:
        slip_max = p.lock_sigmas * p.slip_noise  # one sample: within the sensors' noise of zero
        closed = m.x_c < u.kiss - cal.clutch.open_detect and abs(m.omega_e - m.omega_c) < slip_max
        phase = Phase.ENGAGED if closed else Phase.GO_TO_SLIPPING
        return _enter(s, phase, t, target_gear=m.gear, from_gear=m.gear, launch=False, timeout=Fault.NONE)
    gear = _recovery_gear(m, cal)
    return _enter(s, Phase.SYNCHRONIZATION, t, target_gear=gear, from_gear=m.gear, launch=False, timeout=Fault.NONE)


def phase_init(gear_at_rest: int = 1) -> PhaseState:
    return PhaseState(Phase.STANDBY, 0.0, gear_at_rest, gear_at_rest, 0.0, True, True, Fault.NONE)


class _EntryChanges(TypedDict, total=False):
    """What entering a phase may change besides the phase, its entry time and the dwell."""

    target_gear: int
    from_gear: int
    shift_armed: bool
    launch: bool
    timeout: Fault
    closed: bool


def _enter(s: PhaseState, phase: Phase, t: float, **kw: Unpack[_EntryChanges]) -> PhaseState:
    changes: _EntryChanges = {"closed": False}  # only a FAULT entered from ENGAGED says otherwise
    changes.update(kw)
    return s._replace(phase=phase, t_entry=t, dwell=0.0, **changes)


#: the phases with a bounded time, and the [phases] field that bounds it (s)
_TIMEOUTS: dict[Phase, Callable[[Phases], float]] = {
    Phase.SLIPPING_CLOSING: lambda p: p.timeout_slipping_closing,
    Phase.SLIPPING_OPENING: lambda p: p.timeout_slipping_opening,
    Phase.SYNCHRONIZATION: lambda p: p.timeout_synchronization,
    Phase.GO_TO_SLIPPING: lambda p: p.timeout_go_to_slipping,
}


def _timeout(cal: Calibration, phase: Phase) -> float:
    """Bounded time of the phase (s); 0 for a phase that may last."""
    field = _TIMEOUTS.get(phase)
    return field(cal.phases) if field is not None else 0.0


def next_phase(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """Phase for this cycle from the previous one and this cycle's measurements: lost inputs and phase
    timeouts first (to FAULT), then the transitions out of the current phase."""
    t = u.t
    if m.shift_request == 0 and not s.shift_armed:
        s = s._replace(shift_armed=True)
    ph = s.phase
    if u.inputs_lost and ph != Phase.FAULT:
        # inputs stale: safe state until they are valid again; a locked clutch is kept locked (opening it
        # blind drops the drive torque, and the car must then be re-engaged from wherever it has got to)
        return _enter(s, Phase.FAULT, t, closed=ph == Phase.ENGAGED)
    limit = _timeout(cal, ph)
    if limit > 0.0 and t - s.t_entry > limit:
        return _enter(s, Phase.FAULT, t, timeout=Fault.PHASE_TIMEOUT)
    return _TRANSITIONS[ph](s, m, u, cal)


def _from_standby(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """Launch: the driver presses the pedal with the target gear (1st) in."""
    if m.pedal >= cal.phases.pedal_on and m.gear == s.target_gear and m.synchro == Synchro.IN_GEAR:
        return _enter(s, Phase.GO_TO_SLIPPING, u.t, from_gear=m.gear, launch=True)
    return s


def _from_go_to_slipping(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """The clutch starts to transmit torque (or the driver lifts off during a launch). A launch with the brake
    held waits here at the hill-hold torque until the brake comes off (hill start)."""
    if s.launch and m.pedal < cal.phases.pedal_off:
        return _enter(s, Phase.STANDBY, u.t)
    if u.torque_started and not (s.launch and m.brake >= cal.phases.brake_hold):
        return _enter(s, Phase.SLIPPING_CLOSING, u.t)
    return s


def _from_slipping_closing(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """Lock-up as the slip window shows it (or the driver lifts off during a launch)."""
    p = cal.phases
    if s.launch and m.pedal < p.pedal_off:
        return _enter(s, Phase.STANDBY, u.t)
    if u.locked:
        return _enter(s, Phase.ENGAGED, u.t, launch=False)
    return s


def _from_engaged(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """The driver's shift request opens the clutch; too low an engine speed ends in STANDBY; a slip that
    lasts (breakaway) re-enters slipping-closing."""
    p = cal.phases
    req = m.shift_request
    if req != 0 and s.shift_armed and 1 <= m.gear + req <= N_GEARS:
        return _enter(s, Phase.SLIPPING_OPENING, u.t, target_gear=m.gear + req, from_gear=m.gear, shift_armed=False)
    if m.omega_e < p.omega_engaged_min:
        return _enter(s, Phase.STANDBY, u.t, target_gear=1)
    dwell = s.dwell + cal.cycle.dt if abs(m.omega_e - m.omega_c) > p.slip_breakaway else 0.0
    if dwell >= p.breakaway_dwell:
        return _enter(s, Phase.SLIPPING_CLOSING, u.t)
    return s._replace(dwell=dwell)


def _from_slipping_opening(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """The clutch is seen open (position past the kiss point, no torque over the open window) for open_dwell."""
    p = cal.phases
    open_now = m.x_c >= u.kiss + cal.clutch.open_detect and u.no_torque
    dwell = s.dwell + cal.cycle.dt if open_now else 0.0
    if dwell >= p.open_dwell:
        return _enter(s, Phase.SYNCHRONIZATION, u.t)
    return s._replace(dwell=dwell)


def _from_synchronization(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """The gearbox reports the new gear in."""
    if m.gear == s.target_gear and m.synchro == Synchro.IN_GEAR:
        return _enter(s, Phase.GO_TO_SLIPPING, u.t, launch=False)
    return s


def _from_fault(s: PhaseState, m: Measurements, u: PhaseInputs, cal: Calibration) -> PhaseState:
    """After missing inputs, resume from the measurements once they are back; after a phase timeout, once
    the clutch is open and the driver has lifted off."""
    if u.recovered:
        return recovery_phase(s, m, u, cal)
    if not u.inputs_lost and m.pedal < cal.phases.pedal_off and m.x_c >= u.kiss + cal.clutch.open_detect:
        return _enter(s, Phase.STANDBY, u.t, target_gear=1, launch=True)
    return s


_Transition = Callable[[PhaseState, Measurements, PhaseInputs, Calibration], PhaseState]
_TRANSITIONS: dict[Phase, _Transition] = {
    Phase.STANDBY: _from_standby,
    Phase.GO_TO_SLIPPING: _from_go_to_slipping,
    Phase.SLIPPING_CLOSING: _from_slipping_closing,
    Phase.ENGAGED: _from_engaged,
    Phase.SLIPPING_OPENING: _from_slipping_opening,
    Phase.SYNCHRONIZATION: _from_synchronization,
    Phase.FAULT: _from_fault,
}
