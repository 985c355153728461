"""Upshift planning against a slower engine than the calibration's nominal one (ecu/planning.py)."""

import pytest

from ecu import load_calibration
from ecu.calibration import per_gear
from ecu.planning import plan_at_entry
from hilbus.contract.signals import Measurements, Synchro

CAL = load_calibration()
# 4-5 at gear in on the default drive: engine ~64 rad/s above 5th's synchronous speed, 40 % pedal
M = Measurements(306.0, 242.0, 21.0, 0.016, 2.0e5, -20.0, 5, Synchro.IN_GEAR, 0.4, 0)


def _plan(lag: float):
    return plan_at_entry(CAL, M, 5, -100.0, 0.0, M.omega_c, M.omega_e, lag)


def test_the_nominal_engine_gets_the_calibrated_ramp():
    plan = _plan(CAL.engine_lag.nominal_s)
    assert plan.ramp_time == pytest.approx(per_gear(CAL.references.torque_ramp_time, 5))
    assert plan.ramp_time == _plan(0.0).ramp_time  # no estimate yet: nominal


@pytest.mark.parametrize("factor", [2.5, 5.0])
def test_a_slower_engine_stretches_the_ramp_and_the_design_time_in_proportion(factor):
    nominal, slow = _plan(CAL.engine_lag.nominal_s), _plan(factor * CAL.engine_lag.nominal_s)
    ramp = per_gear(CAL.references.torque_ramp_time, 5)
    assert slow.ramp_time == pytest.approx(factor * ramp)
    # the design time grows by the ramp's growth and leaves ramp_margin after the ramp; the engine's drag
    # (feasibility) may ask for more still, as it does for the nominal engine
    r = CAL.references
    assert slow.duration >= per_gear(r.engagement_time, 5) + (factor - 1.0) * ramp - 1e-12
    assert slow.duration >= slow.ramp_time + r.ramp_margin - 1e-12
    assert slow.duration >= nominal.duration
    assert slow.tc_target == pytest.approx(nominal.tc_target)  # the same torque, taken up more slowly
