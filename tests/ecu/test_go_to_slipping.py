"""Go-to-slipping's close-in rule (ecu/phase_laws.py): at slip_ready, or after ready_wait at the latest,
stretched for a slower engine as the plans are."""

import pytest

from ecu import load_calibration
from ecu.calibration import per_gear
from ecu.controller import ecu_init
from ecu.derived import derive
from ecu.faults import Fault
from ecu.nominal_model import omega_sync
from ecu.phase_laws import CycleInputs, phase_law
from ecu.phases import PhaseState
from hilbus.contract.signals import Measurements, Phase, Synchro

CAL = load_calibration()
D = derive(CAL)
GEAR = 5
OMEGA_W = 21.0
SLIP = per_gear(CAL.references.slip_ready, GEAR) + 30.0  # rad/s: the engine still well above "ready"


def _x_ref_step(t_in_phase: float, engine_lag: float = 0.0) -> float:
    """x_c^ref's change (m) over one cycle in go-to-slipping, the bearing reference held at the hold point."""
    w_c = omega_sync(CAL.model, OMEGA_W, GEAR)
    m = Measurements(w_c + SLIP, w_c, OMEGA_W, 0.02, 2.0e5, -20.0, GEAR, Synchro.IN_GEAR, 0.4, 0)
    s = ecu_init(D, m)
    hold = s.kiss.estimate + CAL.phases.hold_margin
    law = s.law._replace(refs=s.law.refs._replace(x_ref=hold, omega_e_ref=m.omega_e))
    t = 10.0
    ph = PhaseState(Phase.GO_TO_SLIPPING, t - t_in_phase, GEAR, GEAR - 1, 0.0, False, False, Fault(0))
    c = CycleInputs(t, m, ph, False, 0.0, s.kiss, engine_lag)
    return phase_law(D, c, law).refs.x_ref - hold


def test_it_waits_outside_the_kiss_point_until_ready_wait_then_closes_in():
    wait = per_gear(CAL.references.ready_wait, GEAR)
    assert _x_ref_step(wait - 0.002) == 0.0  # held at the hold point: the engine is not ready
    assert _x_ref_step(wait + 0.001) == pytest.approx(-CAL.phases.final_rate * CAL.cycle.dt)  # creeps on


def test_a_slower_engine_waits_in_proportion():
    wait = per_gear(CAL.references.ready_wait, GEAR)
    lag = 3.0 * CAL.engine_lag.nominal_s
    assert _x_ref_step(wait + 0.001, lag) == 0.0
    assert _x_ref_step(3.0 * wait + 0.001, lag) < 0.0
