"""The ECU: one 1 ms base cycle of the gearshift controller (section III of the paper).

``ecu_step`` is the functional core (state in, state out); :class:`Ecu` is the thin shell that keeps
the state between cycles. The ECU sees only :class:`hilbus.contract.signals.Measurements`, as over the bus.

One cycle, in order: the input monitor (``ecu/input_monitor.py``: held or lost inputs), the 10 ms slow
task's sampling, the estimators (T_c hat of eq. 24, ``ecu/estimator.py``; the kiss point,
``ecu/kiss_point.py``), the phase (Fig. 5, ``ecu/phases.py``), the phase's law for the references
(``ecu/phase_laws.py``), the engine torque request (``ecu/engine_torque.py``), the position loop
(``ecu/position_loop.py``), the fault word (``ecu/faults.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from ecu.calibration import Calibration, load_calibration
from ecu.derived import Derived, derive
from ecu.driver_demand import drag, full_load
from ecu.engine_lag import LagState, lag_init, lag_step
from ecu.engine_torque import EngineTorqueState, engine_torque
from ecu.estimator import EstimatorState, estimator_init, estimator_step, sample_interval
from ecu.faults import fault_word
from ecu.input_monitor import MonitorState, Verdict, held_outputs, monitor_step, safe_state_outputs
from ecu.kiss_point import KissState, kiss_init, kiss_step
from ecu.lock_detect import locked as lock_seen
from ecu.open_detect import OpenWindow, no_torque, open_push
from ecu.phase_laws import CycleInputs, LawState, Refs, SlipLoops, SyncLoop, follow_observation, on_entry, phase_law
from ecu.phases import STANDSTILL_SPEED, PhaseInputs, PhaseState, next_phase, phase_init, recovery_phase
from ecu.position_loop import position_loop
from ecu.report_lag import ReportLagState, report_lag_init, report_lag_step
from ecu.sample_window import SampleWindow, window_push
from ecu.speed_loops import C3State
from hilbus.contract.protocols import Controller
from hilbus.contract.signals import FRESH, N_GEARS, Commands, EcuStatus, InputAges, Measurements, Phase, Synchro

#: the 10 ms inputs as the slow task samples them: (gear, synchro, pedal, shift_request, brake)
SlowInputs = tuple[int, Synchro, float, int, float]

#: -, the engine-lag fit uses cycles above this multiple of the idle speed only: below it the engine's own idle
#: governor adds torque the ECU did not ask for
LAG_FIT_ABOVE_IDLE = 1.15
_KISS_OPEN_PHASES = (Phase.STANDBY, Phase.SYNCHRONIZATION, Phase.FAULT, Phase.GO_TO_SLIPPING)  #: bias, arming
_KISS_DETECT_PHASES = (Phase.GO_TO_SLIPPING, Phase.SLIPPING_CLOSING)  #: engagement approaching the kiss point
#: the clutch is open here once the bearing is past the kiss point (the report-lag fit)
_REPORT_LAG_PHASES = (Phase.STANDBY, Phase.SYNCHRONIZATION, Phase.GO_TO_SLIPPING, Phase.SLIPPING_OPENING)


class EcuState(NamedTuple):
    """Everything the ECU keeps from one cycle to the next."""

    k: int  #: cycle counter on the ECU's own clock (its wall time k*dt)
    ph: PhaseState
    est: EstimatorState
    kiss: KissState
    t_c_hat: float  #: N*m, T_c hat of the last cycle (eq. 24)
    law: LawState  #: references and loop states of the phase laws
    engine: EngineTorqueState  #: engine torque request, its lock-up value, C2 integrator
    i_pos: float  #: A, position-loop integrator
    sat_time: float  #: s, time the position loop has been saturated
    slow_in: SlowInputs  #: sampled by the last slow task
    slow_out: tuple[float, int] = (0.0, 1)  #: (synchronizer torque N*m, gear request) issued by the last slow task
    mon: MonitorState = MonitorState()  #: input monitor (late / lost inputs, recovery)
    cmd: Commands | None = None  #: outputs of the last cycle (held while the inputs are late)
    status: EcuStatus | None = None
    lag: LagState | None = None  #: engine torque-response identification (None: from the first computed cycle)
    slip_win: SampleWindow = SampleWindow()  #: slip history of this slipping-closing (lock-up detection)
    open_win: OpenWindow = OpenWindow()  #: engine speed and torque of this slipping-opening (clutch-open test)
    rlag: ReportLagState | None = None  #: the torque report's lag identification (None: from the first cycle)
    plant_cycle: int | None = None  #: the plant cycle of the last call's speed sample (InputAges.plant_cycle)
    #: the time base of phases, plans and the estimator (t = plant_k*dt): the plant's cycles between the speed
    #: samples, the ECU's own (``elapsed``) where they are not counted
    plant_k: int = 0


def ecu_init(d: Derived, m: Measurements) -> EcuState:
    """State on the first sample: at rest, clutch held where it is, engine request = what the engine gives."""
    cal = d.cal
    gear = m.gear if 1 <= m.gear <= N_GEARS else 1
    ph = phase_init(1)
    if abs(m.omega_w) >= STANDSTILL_SPEED:  # started (or restarted) with the car moving: resume from what it measures
        ph = recovery_phase(ph, m, PhaseInputs(0.0, m.engine_torque, cal.clutch.kiss_initial, False), cal)
    law = LawState(
        Refs(
            x_ref=m.x_c,
            omega_e_ref=m.omega_e,
            d_omega_e_ref=0.0,
            omega_c_ref=m.omega_c,
            tc_ref=0.0,
            ts=0.0,
            gear_request=gear,
        ),
        SlipLoops(
            plan=None,
            omega_c_f=m.omega_c,
            c3=C3State(0.0, 0.0),
            tc_ref_f=0.0,
            i_torque=0.0,
            shift=cal.clutch.kiss_initial - d.inverse.kiss,
        ),
        SyncLoop(i_sync=0.0, sync_dir=-1.0),
    )
    return EcuState(
        0,
        ph,
        estimator_init(m.omega_e, m.engine_torque),
        kiss_init(cal.clutch.kiss_initial, m.x_c),
        0.0,
        law,
        EngineTorqueState(m.engine_torque, 0.0, 0.0),
        0.0,
        0.0,
        (m.gear, m.synchro, m.pedal, m.shift_request, m.brake),
    )  # cycle 0 runs the slow task: sampled again


def ecu_step(
    d: Derived, s: EcuState, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False, elapsed: int = 1
) -> tuple[EcuState, Commands, EcuStatus]:
    """One computed base cycle. ``ages``: how old each measurement message's latest value is (from the
    node's receive supervision): late fast inputs hold the outputs, lost ones lead to the safe state
    (Phase.FAULT) and their return to a recovery (``ecu/input_monitor.py``). ``e2e_error``: the node's
    debounced E2E fault, reported in the status. ``elapsed``: base cycles since the last call (more than
    1 after a realtime overrun): the ECU's own clock (``k``, the input monitor, the slow task) follows it.
    Its time base (phase times, plans, the estimator's sample interval) follows the plant's time between the
    speed samples (:func:`plant_cycles`: ``elapsed`` where the plant's cycles are not counted), so that a
    starved plant's pauses do not run the plan ahead of the car; its loops and ramps take one step.

    The stages: input monitor and slow task, estimates (T_c hat, engine lag, kiss point, the lock-up and
    clutch-open windows), the phase (Fig. 5), the phase's references, the outputs (engine torque, bearing)."""
    cal = d.cal
    dt = cal.cycle.dt
    mon, verdict = monitor_step(s.mon, ages, cal.rx, elapsed * dt)
    n = plant_cycles(s, ages, elapsed)
    if verdict is Verdict.HELD and s.cmd is not None and s.status is not None:
        return _hold(d, s, mon, s.cmd, s.status, elapsed, n, ages.plant_cycle)
    lost = verdict is Verdict.LOST
    m, slow_in, slow_tick = _slow_task(s, m, cal.cycle.slow_every, elapsed)
    k, plant_k = s.k + elapsed, s.plant_k + n
    t = plant_k * dt
    e = _estimate(d, s, m, ages, n, plant_k)
    u = PhaseInputs(t, e.tc_hat, e.kiss.estimate, e.started, lost, verdict is Verdict.RECOVERED, e.locked, e.no_torque)
    ph = next_phase(s.ph, m, u, cal)
    tau_e = engine_only_lag(cal, e.lag.tau, e.rlag.tau)
    c = CycleInputs(t, m, ph, ph.phase != s.ph.phase, e.tc_hat, e.kiss, tau_e)
    law = _references(d, s.law, c, e)
    engine, cur, i_pos, sat_time = _outputs(d, s, c, law, tau_e, ages, lost)

    faults = fault_word(cal, m, ph.timeout, lost, e2e_error, sat_time)
    slow_out = (law.refs.ts, law.refs.gear_request) if slow_tick else s.slow_out
    cmd = Commands(cur, engine.te_ref, slow_out[0], slow_out[1])
    status = EcuStatus(ph.phase, ph.target_gear, e.tc_hat, e.kiss.estimate, faults, mon.episodes, False)
    new = EcuState(
        k, ph, e.est, e.kiss, e.tc_hat, law, engine, i_pos, sat_time, slow_in, slow_out, mon, cmd, status, e.lag,
        e.slip_win, e.open_win, e.rlag, ages.plant_cycle, plant_k,
    )  # fmt: skip
    return new, cmd, status


def plant_cycles(s: EcuState, ages: InputAges, elapsed: int) -> int:
    """Base cycles of plant time from the last call's speed sample to this call's: the difference of their
    plant cycles (0 for the same sample; a stalled plant pauses the car while the wall clock runs on), or
    ``elapsed`` where they are not counted (the bench without a plant-pause model, the first call)."""
    if ages.plant_cycle is None or s.plant_cycle is None:
        return elapsed
    return max(ages.plant_cycle - s.plant_cycle, 0)


def _counted(s: EcuState, plant_cycle: int | None) -> bool:
    """The plant's cycles are counted at this call and the last (the time base is the plant's)."""
    return plant_cycle is not None and s.plant_cycle is not None


class Estimates(NamedTuple):
    """What the ECU estimates from this cycle's measurements, before the phase is decided."""

    est: EstimatorState
    tc_hat: float  #: N*m, T_c hat (eq. 24)
    lag: LagState  #: engine torque-response identification
    rlag: ReportLagState  #: torque report's lag identification
    kiss: KissState
    observed: bool  #: a new kiss observation this cycle
    started: bool  #: the clutch started to transmit torque
    slip_win: SampleWindow  #: slip history of this slipping-closing
    open_win: OpenWindow  #: engine speed and torque of this slipping-opening
    locked: bool  #: the slip window shows a locked clutch
    no_torque: bool  #: the open window shows no clutch torque


def _estimate(d: Derived, s: EcuState, m: Measurements, ages: InputAges, n: int, plant_k: int) -> Estimates:
    """T_c hat over the time between the speed samples (``n`` plant cycles since the last call's; without a
    count, from the samples' ages and the ``n`` wall cycles), the engine lag, the kiss point, and the
    windows of the phases that judge a noisy signal over time (lock-up in slipping-closing, no torque in
    slipping-opening)."""
    cal = d.cal
    dt = cal.cycle.dt
    # counted, the estimator's lag is plant time from its last sample to the last call's (held cycles), and the
    # sample is the time base's own (age 0); without a count n is the wall cycles, the samples' ages say the rest
    age = 0.0 if _counted(s, ages.plant_cycle) else ages.speeds
    h = sample_interval(s.est, age, n * dt)
    h = h if h >= 0.5 * dt else 0.0
    lag = _learn_lag(d, s, m, plant_k)
    rlag = s.rlag if s.rlag is not None else report_lag_init(cal.report_lag, s.est.torque_f)
    est, tc_hat = estimator_step(s.est, m.omega_e, m.engine_torque, cal.model.J_e, cal.estimator.tau, h, age, rlag.tau)
    if h > 0.0:  # the fit on the uncompensated estimate: the open clutch's T_c hat is the report's error alone
        clutch_open = s.ph.phase in _REPORT_LAG_PHASES and m.x_c >= s.kiss.estimate + 0.5 * cal.clutch.open_margin
        tc0 = est.torque_f - cal.model.J_e * est.d_omega - s.kiss.bias
        rlag = report_lag_step(cal.report_lag, rlag, est.torque_f, tc0, clutch_open, cal.estimator.tau, h)
    kiss, observed, started = _learn_kiss(d, s, m, tc_hat)
    # after an overrun the window takes the new sample as the next one: for a slipping clutch the compressed gap
    # steepens the slope (never an early lock-up), for a locked one the slip is zero either way; restarting the
    # window instead would never let it fill on a loaded host that overruns every few tens of ms
    slipping = s.ph.phase == Phase.SLIPPING_CLOSING
    win = window_push(s.slip_win, m.omega_e - m.omega_c, d.lock_n) if slipping else SampleWindow()
    opening = s.ph.phase == Phase.SLIPPING_OPENING
    owin = open_push(s.open_win, m.omega_e, m.engine_torque, d.open_n) if opening else OpenWindow()
    return Estimates(
        est,
        tc_hat,
        lag,
        rlag,
        kiss,
        observed,
        started,
        win,
        owin,
        lock_seen(win, d.lock_n, d.lock_mean_max, d.lock_slope_max, dt),
        no_torque(owin, d.open_n, cal.model.J_e, d.open_bound, dt),
    )


def engine_only_lag(cal: Calibration, tau_fit: float, tau_report: float) -> float:
    """The engine's own torque lag (s): the fit from request to report sees the engine and the report's lag in
    series, about their sum for two first-order lags; what the plans and the decoupling need is the engine's."""
    return max(cal.engine_lag.min_s, tau_fit - tau_report)


def _references(d: Derived, law: LawState, c: CycleInputs, e: Estimates) -> LawState:
    """The phase's law after its entry actions; a kiss observation moves the curve shift at once."""
    if e.observed:  # use this engagement's own observation for the curve shift at once
        law = follow_observation(law, e.kiss.last_used - d.inverse.kiss)
    if c.entered:
        law = on_entry(d, c, law)
    return phase_law(d, c, law)


def _outputs(
    d: Derived, s: EcuState, c: CycleInputs, law: LawState, tau: float, ages: InputAges, lost: bool
) -> tuple[EngineTorqueState, float, float, float]:
    """(engine torque state, solenoid current A, position integrator A, time saturated s): the engine torque
    and the position loop on the references, or the safe state's outputs while the inputs are lost."""
    engine = engine_torque(d, c, law, s.engine, s.ph.phase, tau)
    cur, i_pos, sat_time = _bearing(d, s, c, law.refs.x_ref)
    if c.ph.phase == Phase.FAULT and lost:
        locked = (d.cal.position_loop, s.i_pos) if c.ph.closed else None
        cur, i_pos, sat_time, te_ref = safe_state_outputs(d.cal.rx, ages, cur, i_pos, sat_time, engine.te_ref, locked)
        engine = engine._replace(te_ref=te_ref)
    return engine, cur, i_pos, sat_time


def _hold(
    d: Derived,
    s: EcuState,
    mon: MonitorState,
    cmd: Commands,
    status: EcuStatus,
    elapsed: int = 1,
    n: int = 1,
    plant_cycle: int | None = None,
) -> tuple[EcuState, Commands, EcuStatus]:
    """Inputs late but within the fault-tolerant time: every loop and phase clock paused (the phase entry
    time moves with the time base, ``n`` cycles, so references and timeouts do not advance), the outputs held
    (:func:`ecu.input_monitor.held_outputs`). Speed samples that came meanwhile (``plant_cycle`` counted)
    widen the estimator's next interval by their plant time."""
    dt = d.cal.cycle.dt
    cmd, status = held_outputs(d.cal.position_loop, s.i_pos, cmd, status)
    ph = s.ph._replace(t_entry=s.ph.t_entry + n * dt)
    est = s.est._replace(lag=s.est.lag + n * dt) if _counted(s, plant_cycle) else s.est
    new = s._replace(
        k=s.k + elapsed, plant_k=s.plant_k + n, ph=ph, est=est, mon=mon, status=status, plant_cycle=plant_cycle
    )
    return new, cmd, status


def _slow_task(
    s: EcuState, m: Measurements, slow_every: int, elapsed: int = 1
) -> tuple[Measurements, SlowInputs, bool]:
    """The 10 ms slow task: its signals are sampled on every slow_every-th cycle and held in between, as
    the bus delivers them (after an overrun, at the first call past a due cycle). Returns (measurements
    as the cycle sees them, the sample, slow task runs now)."""
    slow_tick = (s.k + elapsed - 1) // slow_every > (s.k - 1) // slow_every
    slow_in: SlowInputs = (m.gear, m.synchro, m.pedal, m.shift_request, m.brake)
    if not slow_tick and slow_in != s.slow_in:
        slow_in = s.slow_in
        m = Measurements(m.omega_e, m.omega_c, m.omega_w, m.x_c, m.p_a, m.engine_torque, *slow_in)
    return m, slow_in, slow_tick


def _learn_lag(d: Derived, s: EcuState, m: Measurements, k: int) -> LagState:
    """The engine-lag fit on this cycle's reported torque after last cycle's request, where the engine could
    follow that request: inside its drag..full-load range with a margin, above the idle governor's speeds."""
    lag_cal, en = d.cal.engine_lag, d.cal.engine
    if s.lag is None:
        return lag_init(lag_cal, m.engine_torque, k)
    u = s.engine.te_ref
    margin = lag_cal.min_step
    usable = (
        m.omega_e > LAG_FIT_ABOVE_IDLE * en.omega_idle
        and drag(en, m.omega_e) + margin < u < full_load(en, m.omega_e) - margin
        and s.cmd is not None
    )
    return lag_step(lag_cal, s.lag, m.engine_torque, u, usable, k, d.cal.cycle.dt)


def _learn_kiss(d: Derived, s: EcuState, m: Measurements, tc_hat: float) -> tuple[KissState, bool, bool]:
    """Kiss-point learning on this cycle's T_c hat: (state, new observation, the clutch started to transmit
    torque). The bias is measured while the clutch is known open (a phase that opens it, the bearing past
    the estimate, no torque seen)."""
    cal = d.cal
    phase = s.ph.phase
    kiss_open = (
        phase in _KISS_OPEN_PHASES
        and m.x_c >= s.kiss.estimate + 0.5 * cal.clutch.open_margin
        and abs(tc_hat - s.kiss.bias) < cal.phases.torque_open
    )
    kiss, observed = kiss_step(
        s.kiss,
        cal.kiss_point,
        m.x_c,
        tc_hat,
        kiss_open,
        phase in _KISS_DETECT_PHASES,
        d.offset_thr,
        cal.estimator.tau,
        cal.cycle.dt,
    )
    # torque without an observation (learning not armed: the clutch was never seen open): twice the threshold,
    # debounced like an observation, since one sample of T_c hat carries the crank wheel's noise (~5 N*m)
    high = tc_hat - kiss.bias > 2.0 * cal.kiss_point.threshold
    kiss = kiss._replace(run_high=s.kiss.run_high + 1 if high else 0)
    return kiss, observed, observed or kiss.run_high >= cal.kiss_point.debounce


def _bearing(d: Derived, s: EcuState, c: CycleInputs, x_ref: float) -> tuple[float, float, float]:
    """Position loop on x_c^ref (velocity feedforward from its slope): (solenoid current A, integrator A,
    time saturated s). The integrator restarts when the clutch starts to open; saturation in ENGAGED does
    not count towards ACTUATOR_SATURATED."""
    dt = d.cal.cycle.dt
    phase = c.ph.phase
    i_pos = 0.0 if c.entered and phase == Phase.SLIPPING_OPENING else s.i_pos
    cur, i_pos, sat = position_loop(d.cal.position_loop, i_pos, x_ref, (x_ref - s.law.refs.x_ref) / dt, c.m.x_c, dt)
    sat_time = s.sat_time + dt if sat and phase != Phase.ENGAGED else 0.0
    return cur, i_pos, sat_time


class Ecu:
    """The ECU shell: ``commands, status = ecu.step(m)`` runs exactly one 1 ms base cycle. A
    :class:`hilbus.contract.protocols.Controller`."""

    def __init__(self, calibration: Calibration) -> None:
        self.calibration = calibration
        self._d = derive(calibration)
        self._s: EcuState | None = None

    @classmethod
    def create(cls, calibration: Calibration | str | Path | None = None) -> Ecu:
        """ECU with the packaged calibration, a TOML path, or a Calibration object."""
        if isinstance(calibration, Calibration):
            return cls(calibration)
        return cls(load_calibration(calibration))

    @property
    def state(self) -> EcuState | None:
        """The state after the last cycle (None before the first)."""
        return self._s

    def step(
        self, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False, elapsed: int = 1
    ) -> tuple[Commands, EcuStatus]:
        """One 1 ms cycle on ``m``; ``ages`` (with the speed sample's plant cycle) and ``e2e_error`` from the
        node's receive supervision, ``elapsed`` base cycles since the last call (from the node's clock)."""
        if self._s is None:
            self._s = ecu_init(self._d, m)
        self._s, cmd, status = ecu_step(self._d, self._s, m, ages, e2e_error, max(1, elapsed))
        return cmd, status

    def signals(self) -> dict[str, Any]:
        """Internal signals of the last cycle (SI units)."""
        s = self._s
        if s is None:
            return {}
        r, slip = s.law.refs, s.law.slip
        lag = s.lag.tau if s.lag is not None else self.calibration.engine_lag.nominal_s
        report_lag = s.rlag.tau if s.rlag is not None else self.calibration.report_lag.nominal_s
        return {
            "t": s.k * self.calibration.cycle.dt,
            "t_plant": s.plant_k * self.calibration.cycle.dt,  #: the time base of phases and plans
            "phase": int(s.ph.phase),
            "target_gear": s.ph.target_gear,
            "omega_e_ref": r.omega_e_ref,
            "d_omega_e_ref": r.d_omega_e_ref,
            "omega_c_ref": r.omega_c_ref,
            "T_c_ref": r.tc_ref,
            "x_c_ref": r.x_ref,
            "T_e_ref": s.engine.te_ref,
            "T_s": r.ts,
            "T_c_hat": s.t_c_hat,
            "T_c_bias": s.kiss.bias,
            "kiss_estimate": s.kiss.estimate,
            "kiss_observations": s.kiss.n_obs,
            "kiss_last_observation": s.kiss.last_obs,
            "curve_shift": slip.shift,
            "i_engine": s.engine.i_engine,
            "i_clutch": slip.c3.integ,
            "i_torque": slip.i_torque,
            "i_position": s.i_pos,
            "i_synchro": s.law.sync.i_sync,
            "faults": int(s.status.faults) if s.status is not None else 0,
            "fault_episodes": s.mon.episodes,
            "held_cycles": s.mon.held_cycles,
            "engine_lag": engine_only_lag(self.calibration, lag, report_lag),
            "report_lag": report_lag,
        }


if TYPE_CHECKING:

    def _ecu_is_a_controller(ecu: Ecu) -> Controller:
        """Static check only: mypy fails here if ``Ecu`` drifts from the Controller Protocol."""
        return ecu
