"""Hill start on 8 % (plant_emulator/data/scenarios/hill_start.toml), ECU and plant in process: the driver
holds the brake, presses the accelerator and lets the brake go as the clutch takes up. The issue's targets:
the launch completes, the car rolls back at most 5 cm, no stall, no FAULT, lurch <= half the paper's."""

import pytest

from amt_hil.closed_loop import run_closed_loop
from hilbus.contract.signals import Phase
from plant_emulator.kpi import PAPER_TABLE_I

LAUNCH_S = 4.0  #: s of the drive: the launch locks up near 2.4 s, then its 1 s jerk window


@pytest.fixture(scope="module")
def hill():
    return run_closed_loop("hill_start", "new", duration=LAUNCH_S, trace=True)


def test_hill_start_launch_meets_the_targets(hill):
    launch = hill.kpis[0]
    assert launch.name == "N-1" and launch.complete and not launch.stall
    assert launch.rollback_m <= 0.05  # the target
    assert launch.slip_accel_lockup <= 0.5 * PAPER_TABLE_I["N-1"][2]
    assert launch.dt_gear_in <= PAPER_TABLE_I["N-1"][1]  # strict: pedal press -> lock-up
    assert hill.faults == 0 and Phase.FAULT not in [p for _, p in hill.phases]
    assert not any(e.kind == "STALL" for e in hill.events)


def test_the_clutch_holds_the_car_before_the_brake_is_let_go(hill):
    """While the brake is held the ECU waits in go-to-slipping at the hill-hold torque; it plans the engagement
    (slipping-closing) only once the brake is off, and by then the driveline holds the car on the grade."""
    rows = hill.trace
    hold = rows[0]["true_T_brake"]  # at rest before any clutch torque: the brake holds the grade alone
    assert hold < 0.0
    first_sc = next(r for r in rows if r["ecu_phase"] == Phase.SLIPPING_CLOSING)
    assert first_sc["true_brake_pedal"] < 0.05  # the calibration's brake_hold
    assert first_sc["true_T_shaft"] >= -hold  # the clutch alone holds the car when the plan starts
    # nowhere between the driver's first letting go and the launch's lock-up is the car pulled back
    t_release = next(r["true_t"] for r in rows if r["true_brake_pedal"] < rows[0]["true_brake_pedal"])
    t_lock = hill.kpis[0].t_lockup
    assert min(r["true_vehicle_speed"] for r in rows if t_release <= r["true_t"] <= t_lock) >= 0.0


def test_hill_start_on_a_worn_clutch_the_ecu_was_not_tuned_on():
    """High wear: the kiss point 4 mm from the ECU's start value. The hold is taken up on the measured torque
    (T_c hat), not on the nominal characteristic, so the clutch still reaches it and the launch completes."""
    res = run_closed_loop("hill_start", "high", duration=LAUNCH_S + 0.5)
    launch = res.kpis[0]
    assert launch.complete and not launch.stall and res.faults == 0
    assert launch.rollback_m <= 0.05
    assert launch.slip_accel_lockup <= 0.5 * PAPER_TABLE_I["N-1"][2]
