"""The friction brake at the wheels (plant_emulator/brake.py): Coulomb friction with stick/slip. Expectations
from the physics only: a held brake keeps the car at rest on a grade with exactly the torque the grade needs
(a bound, never more); released, the car rolls back at g (sin a - f0 cos a) m r^2 / J_w; sliding, the brake
only takes energy out and stops the wheel without reversing it."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from plant_emulator import Plant
from plant_emulator.scenario import InitialState, Scenario

GRADE = math.atan(0.08)  #: 8 % grade [rad]


def brake_plant(params, brake_t, brake_v, gear=1, v0=0.0, grade=GRADE, coast=True) -> Plant:
    """A plant at rest (or at v0 m/s) on the grade, clutch open, with the brake pedal profile (brake_t, brake_v)."""
    sc = Scenario(
        name="brake-test",
        duration_s=5.0,
        pedal_time_s=(0.0,),
        pedal_value=(0.0,),
        initial=InitialState(v0, gear, 83.776, 0.020),
        grade_rad=grade,
        brake_time_s=brake_t,
        brake_value=brake_v,
    )
    return Plant.create(scenario=sc, params=params.replace(gearbox__wheel_held_out_of_gear=not coast))


def run(plant: Plant, seconds: float, gear: int) -> list[dict]:
    """Clutch held open at the valve's null current, no engine torque request; truth() every 1 ms."""
    from tests.plant.plant_helpers import drive

    rec: list[dict] = []
    drive(plant, seconds, plant.params.actuator.null_current_a, 0.0, gear, record=rec)
    return rec


def holding_torque(params) -> float:
    """m g r_w sin(grade): the torque at the wheels that holds the car on the 8 % grade [N*m]."""
    v = params.vehicle
    return v.mass_kg * v.gravity_m_s2 * v.wheel_radius_m * math.sin(GRADE)


def test_held_brake_keeps_the_car_at_rest_on_8_percent_in_gear_with_the_clutch_open(params):
    cap = 0.3 * params.vehicle.brake_max_torque_nm
    assert cap > holding_torque(params)  # 30 % pedal can hold this grade: the test is about the model
    rec = run(brake_plant(params, (0.0,), (0.3,), gear=1), 2.0, gear=1)
    assert all(r["omega_w"] == 0.0 and r["brake_held"] for r in rec)  # exactly at rest, never creeping
    # at rest the brake gives exactly what the grade needs (the shaft torque has died out by the end): a bound
    # it never exceeds, not a torque that pushes the car back
    assert all(abs(r["T_brake"]) <= cap for r in rec)
    assert rec[-1]["T_brake"] == pytest.approx(-holding_torque(params), rel=1e-3)
    assert rec[-1]["brake_work"] == 0.0  # a held brake does no work


def test_released_brake_lets_the_car_roll_back_at_the_grade_acceleration(params):
    """Out of gear, coasting: J_w domega = -r_w m g (sin a + f0 cos a sgn omega) - aero, from rest backwards."""
    v = params.vehicle
    plant = brake_plant(params, (0.0, 0.5, 0.5), (0.3, 0.3, 0.0), gear=0)
    rec = run(plant, 1.5, gear=0)
    held = [r for r in rec if r["t"] <= 0.5]
    assert all(r["omega_w"] == 0.0 for r in held)
    a = -(v.gravity_m_s2 * (math.sin(GRADE) - v.rolling_resistance * math.cos(GRADE))) * (
        v.mass_kg * v.wheel_radius_m**2 / v.j_w_kgm2
    )
    speed = rec[-1]["vehicle_speed"]
    # the rolling resistance ramps in over the 0.05 rad/s band (about 20 ms at this acceleration) and the
    # aerodynamic drag at <= 0.7 m/s is < 0.3 N against 1080 N: together well under 1 % of the speed at 1 s
    assert speed == pytest.approx(a * 1.0, rel=0.01)
    assert rec[-1]["brake_work"] == 0.0 and not rec[-1]["brake_held"]


def test_sliding_brake_takes_energy_out_and_stops_the_wheel_without_reversing_it(params):
    """A car rolling back at 1 m/s, brake at 20 % from t = 0.1 s: it decelerates at (cap - holding torque)/J_w
    (independent of the model's code), stops, and is held; the brake's power is never negative and the kinetic
    energy lost equals the brake's work minus the grade's (energy balance)."""
    v = params.vehicle
    plant = brake_plant(params, (0.0, 0.1, 0.1), (0.0, 0.0, 0.2), gear=0, v0=-1.0)
    rec = run(plant, 1.5, gear=0)
    works = [r["brake_work"] for r in rec]
    assert all(b >= a for a, b in zip(works, works[1:], strict=False))  # dissipated power >= 0
    stop = next(i for i, r in enumerate(rec) if r["brake_held"])
    assert all(r["omega_w"] < 0.0 for r in rec[:stop]) and all(r["omega_w"] == 0.0 for r in rec[stop:])
    cap = 0.2 * v.brake_max_torque_nm
    f_roll = v.mass_kg * v.gravity_m_s2 * v.rolling_resistance * math.cos(GRADE) * v.wheel_radius_m
    r2 = v.wheel_radius_m / v.j_w_kgm2
    speed_on = -1.0 - (holding_torque(params) - f_roll) * r2 * 0.1  # rolled back faster for 0.1 s before
    decel = (cap + f_roll - holding_torque(params)) * r2  # m/s^2 while the brake slides backwards
    t_stop = rec[stop]["t"] - 0.1
    # the hold falls in a 1 ms sample; the aerodynamic drag (< 0.5 N at 1 m/s) moves it by < 0.5 ms
    assert t_stop == pytest.approx(-speed_on / decel, abs=1.5e-3)
    ke0 = 0.5 * v.j_w_kgm2 * (1.0 / v.wheel_radius_m) ** 2
    end = rec[-1]
    # 1/2 J_w w0^2 = brake work + road-load work (negative: rolling back, the grade gives energy) + the bit
    # of kinetic energy the hold removes at the stop sub-step
    assert ke0 == pytest.approx(end["brake_work"] + end["load_work"] + end["event_energy"], rel=1e-6)


def test_no_brake_pedal_is_no_brake(params):
    """Pedal 0 throughout: the same car as a scenario without a [brake] table, to the bit."""
    a = run(brake_plant(params, (0.0,), (0.0,), gear=0), 0.3, gear=0)
    plain = brake_plant(params, (0.0,), (0.0,), gear=0)
    b = run(replace_scenario(plain), 0.3, gear=0)
    assert [r["omega_w"] for r in a] == [r["omega_w"] for r in b]
    assert all(r["T_brake"] == 0.0 and r["brake_work"] == 0.0 for r in a)


def replace_scenario(plant: Plant) -> Plant:
    """The same plant on the scenario without its brake profile (the defaults)."""
    sc = replace(plant.scenario, brake_time_s=(0.0,), brake_value=(0.0,))
    return Plant(plant.params, plant.wear, sc)
