"""Bounded phases and actuator saturation, closed loop with the plant."""

import dataclasses

from ecu import Ecu, load_calibration
from hilbus.contract.signals import Fault, Phase
from plant_emulator import Plant


def test_synchronization_that_never_ends_times_out_into_the_safe_state():
    """The gearbox never reports the new gear: SYNCHRONIZATION must time out, raise PHASE_TIMEOUT and open
    the clutch with the engine back at idle, never hang."""
    cal = load_calibration()
    ecu, plant = Ecu.create(cal), Plant.create(scenario="launch_1_2")
    seen_sync = False
    for _ in range(int(8.0 / 1e-3)):
        m = plant.measurements()
        if seen_sync and m.gear == 2:
            m = dataclasses.replace(m, gear=0)     # the gear-engaged signal is stuck at neutral
        cmd, st = ecu.step(m)
        seen_sync = seen_sync or st.phase == Phase.SYNCHRONIZATION
        plant.step(cmd, 1e-3)
        if st.phase == Phase.FAULT:
            break
    assert seen_sync
    assert st.phase == Phase.FAULT and st.faults & Fault.PHASE_TIMEOUT
    sig = ecu.signals()
    t_fault = sig["t"]
    for _ in range(1000):          # one more second in FAULT: clutch opens, engine towards idle
        m = plant.measurements()
        cmd, st = ecu.step(dataclasses.replace(m, gear=0) if m.gear == 2 else m)
        plant.step(cmd, 1e-3)
    tr = plant.truth()
    assert st.phase in (Phase.FAULT, Phase.STANDBY)
    assert abs(tr["T_c"]) < 1.0
    assert tr["x_c"] > ecu.signals()["kiss_estimate"]
    assert not any(e.kind == "STALL" for e in plant.events)
    assert ecu.signals()["t"] - t_fault > 0.9


def test_saturated_position_loop_recovers_at_once():
    """Kiss estimate so far out that the open position lies beyond the piston's stroke: the position loop
    saturates for the whole standby. When the engagement starts the bearing must move at once (no
    integrator windup), and the integrator stays bounded by the output span."""
    cal = load_calibration().with_kiss_initial(0.0235)      # open position 26 mm > 25 mm stroke
    p = cal.position_loop
    ecu, plant = Ecu.create(cal), Plant.create(scenario="default")
    x_ref_below = None
    moved = None
    for k in range(int(2.5 / 1e-3)):
        m = plant.measurements()
        cmd, _st = ecu.step(m)
        plant.step(cmd, 1e-3)
        sig = ecu.signals()
        assert abs(sig["i_position"]) <= (p.i_max - p.i_min) + 1e-12
        if k == 450:
            assert cmd.solenoid_current == p.i_max      # saturated against the open stop
        if x_ref_below is None and sig["x_c_ref"] < m.x_c - 1e-4:
            x_ref_below, x0 = sig["t"], m.x_c
        if x_ref_below is not None and moved is None and m.x_c < x0 - 0.5e-3:
            moved = sig["t"]
    assert x_ref_below is not None and moved is not None
    assert moved - x_ref_below < 0.06
