"""Sensor models (plant_emulator/sensors.py) against what each part must do by construction: a toothed
wheel's reading from edge times, its gap and its timeout, a first-order lag, gain and offset, noise
statistics, quantisation, a delay in cycles; and the ideal default that leaves the plant's values untouched."""

from __future__ import annotations

import math
import statistics

import pytest

from hilbus.contract.signals import Commands
from plant_emulator import Plant
from plant_emulator.sensors import Sensors, SensorSpec, SensorSpecError, SignalSensor, load_sensor_set

DT = 1e-3


def _bank(name: str, s: SignalSensor, x0: float, seed: int = 0) -> Sensors:
    return Sensors(SensorSpec(seed, ((name, s),)), {name: x0}, DT)


def _run(bank: Sensors, name: str, values) -> list[float]:
    """Readings at the end of each cycle, the true value going linearly to each of ``values`` in turn."""
    out = []
    for k, v in enumerate(values):
        out.append(bank.sample(k * DT, DT, {name: v})[name])
    return out


def test_the_default_plant_reports_its_true_values_exactly():
    plant = Plant.create()
    assert plant.sensor_spec.ideal
    for _ in range(50):
        plant.step(Commands(0.6, 20.0, 0.0, 1))
    m, t = plant.measurements(), plant.truth()
    assert (m.omega_e, m.omega_c, m.omega_w, m.x_c, m.p_a, m.engine_torque) == (
        t["omega_e"],
        t["omega_c"],
        t["omega_w"],
        t["x_c"],
        t["p_a"],
        t["T_e"],
    )


@pytest.mark.parametrize("omega", [40.0, 250.0, 600.0])
def test_a_toothed_wheel_reads_a_steady_speed_within_its_timer_resolution(omega):
    res = 1e-6
    bank = _bank("omega_e", SignalSensor(teeth=60, edge_resolution_s=res), omega)
    readings = _run(bank, "omega_e", [omega] * 500)
    period = 2 * math.pi / 60 / omega  # s between edges
    # the edge span is measured to +-res (both edges floored to the timer): relative error <= res/period
    assert max(abs(r / omega - 1) for r in readings) <= res / (period - res) + 1e-12


def test_a_60_2_wheel_holds_its_reading_across_the_gap_and_still_reads_the_speed():
    omega = 100.0  # rad/s: one revolution in 62.8 ms, a pitch every 1.05 ms, the gap spans 3 pitches
    bank = _bank("omega_e", SignalSensor(teeth=60, missing_teeth=2), omega)
    wheel = bank._channels["omega_e"].wheel
    spans, last = [], None
    for k in range(400):
        bank.sample(k * DT, DT, {"omega_e": omega})
        if last is not None and wheel.t_last != last:
            spans.append(wheel.t_last - last)
        last = wheel.t_last
        assert abs(bank.readings["omega_e"] - omega) < 1e-6 * omega
    pitch_t = 2 * math.pi / 60 / omega
    # between updates: up to one pitch normally (several edges may fall in one cycle), 3 pitches at the gap
    assert max(spans) == pytest.approx(3 * pitch_t, rel=1e-6)


def test_a_wheel_at_rest_times_out_to_zero_and_has_no_noise():
    s = SignalSensor(teeth=32, timeout_s=0.05, noise_sd=0.5)
    bank = _bank("omega_c", s, 0.0)
    readings = _run(bank, "omega_c", [0.0] * 100)
    assert all(r == 0.0 for r in readings[50:])  # at t > timeout_s: no edge since t = 0


def test_a_decelerating_wheel_reads_the_speed_of_its_last_pitch():
    # speed falling linearly at -2000 rad/s^2 from 300 rad/s: the reading is the mean speed over the last
    # edge span, so it lags the true speed by about half a pitch time, never by more than one span
    bank = _bank("omega_c", SignalSensor(teeth=32), 300.0)
    w = [300.0 - 2000.0 * (k + 1) * DT for k in range(100)]
    readings = _run(bank, "omega_c", w)
    for k in range(10, 100):
        span = 2 * math.pi / 32 / w[k]
        assert w[k] <= readings[k] <= w[k] + 2000.0 * (span + DT) + 1e-9


def test_a_lag_reaches_63_percent_at_its_time_constant():
    bank = _bank("engine_torque", SignalSensor(lag_s=0.02), 0.0)
    readings = _run(bank, "engine_torque", [100.0] * 100)
    a = 0.02 / (0.02 + DT)  # backward Euler: y_k = 100 * (1 - a^k) after k cycles
    assert all(r == pytest.approx(100.0 * (1 - a ** (k + 1)), rel=1e-12) for k, r in enumerate(readings))
    k63 = next(k for k, r in enumerate(readings) if r >= 100.0 * (1 - math.exp(-1)))
    assert abs((k63 + 1) * DT - 0.02) <= 1.5 * DT  # the discretisation's lag: half a cycle, plus the sampling


def test_gain_offset_quantisation_and_delay():
    s = SignalSensor(gain_error=0.05, offset=1e-4, resolution=1e-5, delay_s=0.003)
    bank = _bank("x_c", s, 0.010)
    values = [0.010 + 1e-4 * k for k in range(20)]
    readings = _run(bank, "x_c", values)
    for k in range(3, 20):
        expected = round((1.05 * values[k - 3] + 1e-4) / 1e-5) * 1e-5
        assert readings[k] == pytest.approx(expected, abs=1e-12)
    assert readings[0] == pytest.approx(round((1.05 * 0.010 + 1e-4) / 1e-5) * 1e-5)  # the initial value held


def test_noise_has_the_given_standard_deviation_and_is_reproducible():
    n, sd = 20000, 2.0e4
    readings = _run(_bank("p_a", SignalSensor(noise_sd=sd), 1e6), "p_a", [1e6] * n)
    err = [r - 1e6 for r in readings]
    # sampling bounds at 5 standard errors: mean sd/sqrt(n), standard deviation sd/sqrt(2n)
    assert abs(statistics.fmean(err)) < 5 * sd / math.sqrt(n)
    assert abs(statistics.pstdev(err) / sd - 1) < 5 / math.sqrt(2 * n)
    assert readings == _run(_bank("p_a", SignalSensor(noise_sd=sd), 1e6), "p_a", [1e6] * n)
    assert readings != _run(_bank("p_a", SignalSensor(noise_sd=sd), 1e6, seed=1), "p_a", [1e6] * n)


def test_one_signals_settings_do_not_move_another_signals_noise():
    def omega_e_noise(other_sd: float) -> list[float]:
        spec = SensorSpec(3, (("omega_e", SignalSensor(noise_sd=0.3)), ("omega_c", SignalSensor(noise_sd=other_sd))))
        bank = Sensors(spec, {"omega_e": 100.0, "omega_c": 50.0}, DT)
        return [bank.sample(k * DT, DT, {"omega_e": 100.0, "omega_c": 50.0})["omega_e"] for k in range(100)]

    assert omega_e_noise(0.5) == omega_e_noise(5.0)


def test_the_realistic_set_drives_the_plant_and_the_truth_stays_true():
    plant = Plant.create(sensors="realistic")
    twin = Plant.create()
    for _ in range(200):
        cmd = Commands(0.6, 20.0, 0.0, 1)
        plant.step(cmd)
        twin.step(cmd)
    assert plant.truth()["omega_e"] == twin.truth()["omega_e"]  # sensors never feed back into the physics
    m = plant.measurements()
    assert m.omega_e != plant.truth()["omega_e"] and abs(m.omega_e - plant.truth()["omega_e"]) < 5.0


def test_a_table_refines_its_preset():
    spec = SensorSpec.from_mapping({"preset": "realistic", "seed": 7, "omega_e": {"noise_sd": 1.0}}, "test")
    base = load_sensor_set("realistic")
    assert spec.seed == 7 and spec.sensor("omega_e").noise_sd == 1.0
    assert spec.sensor("omega_e").teeth == 60 and spec.sensor("x_c") == base.sensor("x_c")


@pytest.mark.parametrize(
    ("table", "names"),
    [
        ({"omega_x": {}}, "omega_x: unknown signal"),
        ({"omega_e": {"noise": 1.0}}, "noise: unknown key"),
        ({"omega_e": {"noise_sd": -1.0}}, "noise_sd: -1.0 must be finite and >= 0"),
        ({"omega_e": {"noise_sd": math.nan}}, "must be finite"),
        ({"x_c": {"teeth": 60}}, "teeth: a toothed-wheel key on a signal that is not a speed"),
        ({"omega_e": {"teeth": 60.5}}, "teeth: 60.5 is not an integer"),
        ({"omega_e": {"teeth": 60, "missing_teeth": 30}}, "missing_teeth: 30 must be below half"),
        ({"omega_e": {"gain_error": 2.0}}, "gain_error: 2.0 is outside"),
        ({"preset": "nosuch"}, "no sensor set 'nosuch'"),
        ({"seed": "one"}, "seed: 'one' is not an integer"),
    ],
)
def test_bad_tables_are_one_line_naming_the_file_and_the_key(table, names):
    with pytest.raises(SensorSpecError) as exc:
        SensorSpec.from_mapping(table, "scenario file x.toml")
    msg = str(exc.value)
    assert "\n" not in msg and "x.toml" in msg and names in msg
