"""Stale inputs (the node's receive supervision reports Fault.RX_TIMEOUT): the controller goes to its safe
state, the plant sees the clutch open and the engine kept alive, and the ECU recovers once inputs return."""

from __future__ import annotations

from ecu import Ecu
from hilbus.contract.signals import Fault, Phase
from plant_emulator import Plant

DT = 1e-3


def test_receive_timeout_opens_the_clutch_and_recovers():
    ecu, plant = Ecu.create(), Plant.create(clutch="new", scenario="default")
    phase = Phase.STANDBY
    # drive until the car is engaged in 2nd (well after the 1-2 shift)
    for _ in range(30_000):
        cmd, st = ecu.step(plant.measurements())
        plant.step(cmd, DT)
        phase = st.phase
        if phase == Phase.ENGAGED and plant.measurements().gear == 2 and plant.t > 6.0:
            break
    assert phase == Phase.ENGAGED and plant.truth()["locked"]
    kiss = plant.params.clutch.curve("new").x_kiss_m

    seen = []
    for _ in range(400):   # 0.4 s of stale inputs
        cmd, st = ecu.step(plant.measurements(), rx_faults=Fault.RX_TIMEOUT)
        plant.step(cmd, DT)
        seen.append(st)
    assert all(s.phase == Phase.FAULT and s.faults & Fault.RX_TIMEOUT for s in seen)
    truth = plant.truth()
    assert truth["x_c"] > kiss and abs(truth["T_c"]) < 1.0        # clutch open: no torque to the wheels
    assert truth["engine_running"] and truth["omega_e"] > plant.params.engine.stall_speed_rad_s

    # inputs valid again: the ECU leaves FAULT once the driver lifts off (the default drive holds its pedal,
    # so it stays in FAULT, never re-engaging on its own with the pedal pressed)
    cmd, st = ecu.step(plant.measurements())
    assert st.phase == Phase.FAULT and not st.faults & Fault.RX_TIMEOUT
