"""Upshift planning against a slower engine than the calibration's nominal one (ecu/planning.py)."""

import dataclasses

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


def test_a_low_pedal_plan_carries_the_floor_torque_and_is_shorter_for_it():
    # 15 % pedal: the driver's torque alone (share 1 on 2nd) would pull the engine down slowly (feasible_duration)
    # 1-2 at gear in, 15 % pedal: engine 246 rad/s, 2nd's synchronous speed 146 (the pedal15 drive)
    omega_w = 146.0 / (per_gear(CAL.model.gear_ratios, 2) * CAL.model.final_drive)
    low = dataclasses.replace(M, omega_e=246.0, omega_c=146.0, omega_w=omega_w, pedal=0.15, gear=2)
    floor = per_gear(CAL.references.upshift_torque_min, 2)
    plan = plan_at_entry(CAL, low, 2, -100.0, 0.0, low.omega_c, low.omega_e, 0.0)
    assert plan.tc_target == pytest.approx(floor)
    no_floor = dataclasses.replace(CAL, references=dataclasses.replace(CAL.references, upshift_torque_min=(0.0,) * 5))
    without = plan_at_entry(no_floor, low, 2, -100.0, 0.0, low.omega_c, low.omega_e, 0.0)
    assert without.tc_target < floor and without.duration > plan.duration


def test_the_default_drives_pedal_is_above_the_floor():
    plan = _plan(CAL.engine_lag.nominal_s)  # 40 % pedal, 5th
    assert plan.tc_target > per_gear(CAL.references.upshift_torque_min, 5)
