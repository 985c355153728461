"""Bounded phases and actuator saturation, closed loop with the plant on the bench."""

import dataclasses

from ecu import Ecu, load_calibration
from hilbus.bench import Bench, cycles
from hilbus.contract.signals import Fault, Measurements, Phase
from plant_emulator import Plant


class StuckInNeutral:
    """Sensor model: once armed, the gear-engaged signal reads neutral whenever the gearbox is in 2nd."""

    def __init__(self) -> None:
        self.armed = False

    def __call__(self, t: float, m: Measurements) -> Measurements:
        return dataclasses.replace(m, gear=0) if self.armed and m.gear == 2 else m


def test_synchronization_that_never_ends_times_out_into_the_safe_state():
    """The gearbox never reports the new gear: SYNCHRONIZATION must time out, raise PHASE_TIMEOUT and open
    the clutch with the engine back at idle, never hang."""
    cal = load_calibration()
    ecu, plant = Ecu.create(cal), Plant.create(scenario="launch_1_2")
    stuck = StuckInNeutral()

    def arm(step):
        stuck.armed = stuck.armed or step.status.phase == Phase.SYNCHRONIZATION

    bench = Bench(plant, ecu, sensors=stuck, observers=[arm])
    st = bench.run(cycles(8.0), until=lambda step: step.status.phase == Phase.FAULT).status
    assert stuck.armed
    assert st.phase == Phase.FAULT and st.faults & Fault.PHASE_TIMEOUT
    t_fault = ecu.signals()["t"]
    st = bench.run(1000).status  # one more second in FAULT: clutch opens, engine towards idle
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
    cal = load_calibration().with_kiss_initial(0.0235)  # open position 26 mm > 25 mm stroke
    p = cal.position_loop
    bench = Bench(Plant.create(scenario="default"), Ecu.create(cal))
    x_ref_below = None
    moved = None
    for k in range(cycles(2.5)):
        step = bench.step()
        m, sig = step.measurements, step.signals()
        assert abs(sig["i_position"]) <= (p.i_max - p.i_min) + 1e-12
        if k == 450:
            assert step.commands.solenoid_current == p.i_max  # saturated against the open stop
        if x_ref_below is None and sig["x_c_ref"] < m.x_c - 1e-4:
            x_ref_below, x0 = sig["t"], m.x_c
        if x_ref_below is not None and moved is None and m.x_c < x0 - 0.5e-3:
            moved = sig["t"]
    assert x_ref_below is not None and moved is not None
    assert moved - x_ref_below < 0.06
