"""Late and lost inputs, closed loop with the plant in process: the node would hand the controller the last
valid measurements and their age; here the test does the same. Below the hold limit nothing changes;
within the fault-tolerant time the outputs are held; beyond it the safe state (clutch open, engine alive);
when the inputs are back for the recovery time the ECU resumes from what it measures, pedal still pressed."""

from __future__ import annotations

import math

import pytest

from ecu import Ecu, load_calibration
from ecu.input_monitor import MonitorState, Verdict, monitor_step
from hilbus.bench import Bench, HoldOnLoss, cycles
from hilbus.contract.messages import BASE_PERIOD_S as DT
from hilbus.contract.signals import Fault, InputAges, Phase
from plant_emulator import Plant

CAL = load_calibration()
RX = CAL.rx


def _ages(fast: float, slow: float = 0.0) -> InputAges:
    return InputAges(fast, fast, slow, slow)


# -- the monitor alone -----------------------------------------------------------------------------
def test_monitor_levels_follow_the_calibration():
    s = MonitorState()
    assert monitor_step(s, _ages(RX.hold_after), RX, DT)[1] is Verdict.FRESH
    assert monitor_step(s, _ages(RX.hold_after + 1e-4), RX, DT)[1] is Verdict.HELD
    assert monitor_step(s, _ages(RX.fault_time_fast), RX, DT)[1] is Verdict.HELD
    s_lost, v = monitor_step(s, _ages(RX.fault_time_fast + 1e-4), RX, DT)
    assert v is Verdict.LOST and s_lost.lost and s_lost.episodes == 1
    assert monitor_step(s, _ages(0.0, RX.fault_time_slow + 1e-4), RX, DT)[1] is Verdict.LOST
    assert monitor_step(s, _ages(0.0, math.inf), RX, DT)[1] is Verdict.LOST


def test_recovery_needs_fresh_inputs_without_a_break_for_the_recovery_time():
    s, _ = monitor_step(MonitorState(), _ages(1.0), RX, DT)
    n = round(RX.recovery_time / DT)
    verdicts = []
    for k in range(2 * n):
        stale = k == n // 2  # one late sample restarts the debounce
        s, v = monitor_step(s, _ages(RX.hold_after * 2 if stale else 0.0), RX, DT)
        verdicts.append(v)
    first = verdicts.index(Verdict.RECOVERED)
    assert first == n // 2 + n  # n fresh cycles after the break
    assert all(v is Verdict.LOST for v in verdicts[:first]) and verdicts[first + 1] is Verdict.FRESH
    assert s.episodes == 1 and not s.lost


# -- closed loop -----------------------------------------------------------------------------------
class Loop:
    """Plant + ECU on the bench; ``run(n, lost=...)`` steps n cycles, the ECU seeing the last valid sample
    and its age while the inputs are lost (:class:`hilbus.bench.HoldOnLoss`)."""

    def __init__(self, scenario: str = "default") -> None:
        self.plant = Plant.create(clutch="new", scenario=scenario)
        self.inputs = HoldOnLoss()
        self.statuses = []
        self.bench = Bench(
            self.plant, Ecu.create(), inputs=self.inputs, observers=[lambda step: self.statuses.append(step.status)]
        )

    @property
    def ecu(self) -> Ecu:
        return self.bench.controller

    @ecu.setter
    def ecu(self, ecu: Ecu) -> None:
        self.bench.controller = ecu

    def run(self, n: int, lost: bool = False) -> None:
        self.inputs.lost = lost
        self.bench.run(n)

    def until(self, cond, limit_s: float) -> None:
        self.inputs.lost = False
        last = self.bench.run(cycles(limit_s), until=lambda step: cond(step.status))
        if last is None or not cond(last.status):
            raise AssertionError("condition not reached")


@pytest.fixture
def engaged_in_second():
    loop = Loop()
    loop.until(
        lambda st: st.phase == Phase.ENGAGED and loop.plant.measurements().gear == 2 and loop.plant.t > 6.0, 30.0
    )
    assert loop.plant.truth()["locked"]
    return loop


def test_a_loss_within_the_fault_tolerant_time_holds_the_outputs_and_changes_no_phase(engaged_in_second):
    loop = engaged_in_second
    n_hold = round(RX.fault_time_fast / DT) - 2
    loop.run(n_hold, lost=True)
    held = loop.statuses[-n_hold:]
    n_fresh = round(RX.hold_after / DT)  # ages up to the hold limit still count as fresh
    assert all(st.phase == Phase.ENGAGED and not st.faults & Fault.RX_TIMEOUT for st in held)
    assert all(st.inputs_held for st in held[n_fresh + 1 :]) and not held[0].inputs_held
    loop.run(200)
    assert all(st.phase == Phase.ENGAGED and st.fault_episodes == 0 for st in loop.statuses[-200:])
    assert loop.plant.truth()["locked"] and not any(e.kind == "STALL" for e in loop.plant.events)


def _lose(loop: Loop, n: int) -> list:
    """n cycles without any plant input; checks the fault comes exactly after the fault-tolerant time."""
    start = len(loop.statuses)
    loop.run(n, lost=True)
    lost = loop.statuses[start:]
    first_fault = next(i for i, st in enumerate(lost) if st.phase == Phase.FAULT)
    # cycle i of the loss sees an age of (i + 1) ms: the first above the fault-tolerant time is i = FTTI/dt
    assert first_fault == round(RX.fault_time_fast / DT)
    assert all(st.faults & Fault.RX_TIMEOUT and st.fault_episodes == 1 for st in lost[first_fault:])
    return lost


def _recover(loop: Loop) -> list[Phase]:
    """Fresh inputs again until ENGAGED: the phases the ECU went through, one entry per change."""
    back = len(loop.statuses)
    loop.until(lambda st: st.phase == Phase.ENGAGED, 5.0)
    phases = [st.phase for st in loop.statuses[back:]]
    n_rec = round(RX.recovery_time / DT)  # the n_rec-th fresh cycle is the one that recovers
    assert all(p == Phase.FAULT for p in phases[: n_rec - 1]) and phases[n_rec - 1] != Phase.FAULT
    assert loop.statuses[-1].fault_episodes == 1 and not loop.statuses[-1].faults & Fault.RX_TIMEOUT
    return [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]


def test_a_long_loss_while_engaged_keeps_the_clutch_locked_and_the_ecu_resumes_engaged(engaged_in_second):
    loop = engaged_in_second
    te_before = loop.ecu.signals()["T_e_ref"]
    n_events = len(loop.plant.events)
    _lose(loop, 400)  # 0.4 s without any plant input
    assert loop.plant.truth()["locked"]
    # the engine torque request ramps to zero at the 2nd-gear engaged rate: 340 ms at 290 N*m/s from the fault
    rate = loop.ecu.calibration.engine.engaged_torque_rate[1]
    expected = max(te_before - rate * (0.400 - RX.fault_time_fast), 0.0)
    assert abs(loop.ecu.signals()["T_e_ref"] - expected) <= rate * 2 * DT
    assert loop.plant.measurements().pedal > 0.3  # the driver never lifts off
    assert _recover(loop) == [Phase.FAULT, Phase.ENGAGED]
    assert [e.kind for e in loop.plant.events[n_events:] if e.kind in ("STALL", "BREAKAWAY")] == []


def test_a_long_loss_in_mid_slip_opens_the_clutch_then_the_ecu_re_engages_with_the_pedal_pressed():
    loop = Loop()
    loop.until(lambda st: st.phase == Phase.SLIPPING_CLOSING and loop.plant.t > 5.0, 30.0)
    loop.run(100)  # 0.1 s into the 1-2 engagement
    assert loop.statuses[-1].phase == Phase.SLIPPING_CLOSING
    kiss = loop.plant.params.clutch.curve("new").x_kiss_m
    _lose(loop, 400)
    truth = loop.plant.truth()
    assert truth["x_c"] > kiss and abs(truth["T_c"]) < 1.0  # clutch open: the safe state
    assert truth["engine_running"] and truth["omega_e"] > loop.plant.params.engine.stall_speed_rad_s
    assert loop.plant.measurements().pedal > 0.3
    assert _recover(loop) == [Phase.FAULT, Phase.GO_TO_SLIPPING, Phase.SLIPPING_CLOSING, Phase.ENGAGED]
    assert not any(e.kind == "STALL" for e in loop.plant.events)


def test_a_loss_at_a_standstill_recovers_to_standby():
    loop = Loop()
    loop.run(100)
    assert loop.statuses[-1].phase == Phase.STANDBY
    loop.run(200, lost=True)
    assert loop.statuses[-1].phase == Phase.FAULT
    assert loop.plant.measurements().pedal == 0.0  # the default drive presses the pedal at 0.5 s
    n = round(RX.recovery_time / DT)
    loop.run(n)
    assert [st.phase for st in loop.statuses[-n:]] == [Phase.FAULT] * (n - 1) + [Phase.STANDBY]


def test_an_ecu_started_with_the_car_moving_resumes_from_what_it_measures(engaged_in_second):
    """A restarted ECU (fresh state) meets the car engaged in 2nd: it goes straight to ENGAGED."""
    loop = engaged_in_second
    loop.ecu = Ecu.create()
    loop.run(300)
    assert [st.phase for st in loop.statuses[-300:]] == [Phase.ENGAGED] * 300
    assert not any(e.kind == "STALL" for e in loop.plant.events)
