"""SI dataclasses <-> DBC signals: unit conversions against hand-computed numbers, what one trip through
the bus costs, and every enum value surviving it."""

from __future__ import annotations

import itertools
import math
import random

import pytest

from hilbus.bus.codec import Codec
from hilbus.contract.mapping import (
    commands_to_signals,
    measurements_to_signals,
    quantize,
    quantize_commands,
    quantize_measurements,
    quantize_status,
    signals_to_commands,
    signals_to_measurements,
    signals_to_status,
    status_to_signals,
)
from hilbus.contract.signals import Commands, EcuStatus, Fault, Measurements, Phase, Synchro
from tests.secoc_helpers import synced

RPM = 60.0 / (2 * math.pi)

M0 = Measurements(
    omega_e=100.0,
    omega_c=-2.0,
    omega_w=30.0,
    x_c=0.012,
    p_a=30e5,
    engine_torque=-12.5,
    gear=3,
    synchro=Synchro.SYNCHRONIZING,
    pedal=0.5,
    shift_request=1,
)


def test_units_at_the_boundary():
    sig = measurements_to_signals(M0)
    assert sig["PLANT_Speeds"]["EngineSpeed"] == pytest.approx(954.929658551)  # 100 rad/s in rpm
    assert sig["PLANT_Speeds"]["ClutchSpeed"] == pytest.approx(-19.0985931710)
    assert sig["PLANT_ClutchLoop"]["BearingPosition"] == pytest.approx(12.0)  # mm
    assert sig["PLANT_ClutchLoop"]["ActuatorPressure"] == pytest.approx(30.0)  # bar
    assert sig["PLANT_ClutchLoop"]["EngineTorqueActual"] == -12.5
    assert sig["PLANT_Driver"]["AccelPedal"] == pytest.approx(50.0)  # %
    assert sig["PLANT_Driver"]["ShiftRequest"] == 1
    st = status_to_signals(EcuStatus(Phase.GO_TO_SLIPPING, 4, 10.0, 0.0161, Fault.E2E_ERROR))["ECU_Status"]
    assert st["Phase"] == 5 and st["KissPointEstimate"] == pytest.approx(16.1) and st["FaultE2E"] == 1
    assert st["FaultRxTimeout"] == 0
    assert st["FaultEpisodes"] == 0 and st["InputsHeld"] == 0
    st = status_to_signals(EcuStatus(Phase.FAULT, 2, 0.0, 0.016, Fault.RX_TIMEOUT, 33, True))["ECU_Status"]
    assert st["FaultEpisodes"] == 1 and st["InputsHeld"] == 1 and st["FaultRxTimeout"] == 1  # 5 bits: 33 mod 32


def _random_measurements(rng: random.Random) -> Measurements:
    return Measurements(
        omega_e=rng.uniform(0, 750),
        omega_c=rng.uniform(-40, 750),
        omega_w=rng.uniform(-20, 250),
        x_c=rng.uniform(0, 0.025),
        p_a=rng.uniform(0, 60e5),
        engine_torque=rng.uniform(-100, 350),
        gear=rng.randrange(6),
        synchro=rng.choice(list(Synchro)),
        pedal=rng.uniform(0, 1),
        shift_request=rng.choice((-1, 0, 1)),
    )


def test_bus_trip_costs_at_most_half_a_resolution_step():
    """Resolution budget in SI: 0.125 rpm (speeds; 0.0625 rpm wheel), 1 µm, 0.01 bar, 0.01 N·m, 0.1 %."""
    plant, ecu = Codec("PLANT"), Codec("ECU")
    rng = random.Random(7)
    half = {
        "omega_e": 0.0625 / RPM,
        "omega_c": 0.0625 / RPM,
        "omega_w": 0.03125 / RPM,
        "x_c": 0.5e-6,
        "p_a": 0.005e5,
        "engine_torque": 0.005,
        "pedal": 0.0005,
    }
    for _ in range(300):
        m = _random_measurements(rng)
        frames = {n: plant.encode(n, v) for n, v in measurements_to_signals(m).items()}
        latest = {n: ecu.decode(f).signals for n, f in frames.items()}
        back = signals_to_measurements(latest)
        assert back == quantize_measurements(m, plant) == quantize(m, ecu)
        for field, tol in half.items():
            assert abs(getattr(back, field) - getattr(m, field)) <= tol * (1 + 1e-9), field
        assert (back.gear, back.synchro, back.shift_request) == (m.gear, m.synchro, m.shift_request)


def test_commands_and_status_round_trip():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    synced(plant, ecu)
    rng = random.Random(11)
    for _ in range(200):
        c = Commands(
            solenoid_current=rng.uniform(0, 2),
            engine_torque_request=rng.uniform(-100, 350),
            synchro_torque=rng.uniform(0, 650),
            gear_request=rng.randrange(6),
        )
        latest = {n: plant.decode(ecu.encode(n, v)).signals for n, v in commands_to_signals(c).items()}
        back = signals_to_commands(latest)
        assert back == quantize_commands(c, ecu)
        assert abs(back.solenoid_current - c.solenoid_current) <= 0.25e-3 + 1e-12  # 0.5 mA / 2
        assert abs(back.engine_torque_request - c.engine_torque_request) <= 0.005 + 1e-9
        assert abs(back.synchro_torque - c.synchro_torque) <= 0.005 + 1e-9
        assert back.gear_request == c.gear_request
    for phase, flags in itertools.product(Phase, range(64)):
        s = EcuStatus(phase, 2, 123.456, 0.0157, Fault(flags))
        back = signals_to_status({n: plant.decode(ecu.encode(n, v)).signals for n, v in status_to_signals(s).items()})
        assert back.phase is phase and back.faults == Fault(flags) and back.target_gear == 2
        assert back == quantize_status(s, ecu)
        assert abs(back.kiss_point_estimate - 0.0157) <= 0.25e-6


def test_out_of_range_values_saturate_at_the_dbc_limits():
    plant = Codec("PLANT")
    m = Measurements(
        omega_e=2000.0,
        omega_c=-500.0,
        omega_w=1e4,
        x_c=-0.001,
        p_a=-5e5,
        engine_torque=1e4,
        gear=3,
        synchro=Synchro.IN_GEAR,
        pedal=1.7,
        shift_request=0,
    )
    q = quantize_measurements(m, plant)
    assert q.omega_e == pytest.approx(8000 / RPM) and q.omega_c == pytest.approx(-500 / RPM)
    assert q.omega_w == pytest.approx(3500 / RPM) and q.x_c == 0.0 and q.p_a == pytest.approx(-1e5)
    assert q.engine_torque == pytest.approx(350.0) and q.pedal == pytest.approx(1.0)


def test_start_values_map_to_a_neutral_standstill():
    ecu = Codec("ECU")
    m = signals_to_measurements(ecu.initial_values())
    assert m == Measurements(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, Synchro.IN_GEAR, 0.0, 0)
    s = signals_to_status(ecu.initial_values())
    assert s.phase is Phase.STANDBY and s.faults == Fault.NONE
    c = signals_to_commands(ecu.initial_values())
    assert c == Commands(0.0, 0.0, 0.0, 0)
