"""Plant parameter overrides (``--set section.field=value``, a scenario's ``[plant]`` table): they reach the
packed array and the physics, and every bad one is a single line naming the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hilbus.contract.signals import Commands
from plant_emulator import Plant
from plant_emulator import param_array as pa
from plant_emulator.param_overrides import OverrideError, apply_overrides, parse_set
from plant_emulator.scenario import load_scenario
from tests.plant.plant_helpers import make_scenario


def test_no_overrides_is_the_same_packed_array():
    a, b = Plant.create(), Plant.create(overrides={})
    assert a.p.tobytes() == b.p.tobytes() and b.overrides == {}


def test_override_reaches_the_packed_array(params):
    pl = Plant.create(overrides=parse_set(["vehicle.mass_kg=2760", "clutch.wear.new.t_max_nm=700"]))
    assert pl.p[pa.P_MASS] == 2760.0
    v = params.vehicle
    assert pl.p[pa.P_JW] == pytest.approx(2760.0 * v.wheel_radius_m**2 + v.wheels_inertia_kgm2, rel=1e-15)
    assert pl.params.clutch.wear["new"].t_max_nm == 700.0
    assert pl.params.clutch.wear["high"] == params.clutch.wear["high"]  # the other curves untouched
    assert pl.overrides == {"vehicle.mass_kg": 2760, "clutch.wear.new.t_max_nm": 700}


def _coast(mass_kg: float, seconds: float = 0.5) -> tuple[float, float]:
    """Coast down in neutral on aerodynamic drag alone (no rolling resistance, flat, wheel free): (v_end, k)
    with k of dv/dt = -k v^2 from the parameters (an independent expectation)."""
    sets = {
        "vehicle.mass_kg": mass_kg,
        "vehicle.rolling_resistance": 0.0,
        "vehicle.grade_rad": 0.0,
        "gearbox.wheel_held_out_of_gear": False,
    }
    pl = Plant.create(scenario=make_scenario(gear=0, v0=30.0), overrides=sets)
    v = pl.params.vehicle
    m_eq = v.mass_kg + v.wheels_inertia_kgm2 / v.wheel_radius_m**2
    k = 0.5 * v.air_density_kg_m3 * v.drag_coefficient * v.frontal_area_m2 / m_eq
    cmd = Commands(pl.params.actuator.null_current_a, 0.0, 0.0, 0)
    for _ in range(round(seconds / 1e-3)):
        pl.step(cmd, 1e-3)
    return pl.truth()["vehicle_speed"], k


def test_doubled_mass_halves_the_coast_down_deceleration():
    """dv/dt = -k v^2, k = rho Cd A / (2 m_eq): v(t) = v0 / (1 + k v0 t). RK4 at 1 ms on this smooth ODE is
    exact to ~1e-12; both runs must match the closed form to 1e-9 relative, and m_eq (mass + wheels'
    J/r^2) roughly doubles, so the speed lost halves within the wheels' share (a few per cent)."""
    v0, t = 30.0, 0.5
    lost = {}
    for m in (1380.0, 2760.0):
        v_end, k = _coast(m, t)
        assert v_end == pytest.approx(v0 / (1.0 + k * v0 * t), rel=1e-9)
        lost[m] = v0 - v_end
    assert lost[2760.0] / lost[1380.0] == pytest.approx(0.5, abs=0.02)
    assert lost[2760.0] < 0.51 * lost[1380.0]


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("vehicle.mas_kg", 1600, "did you mean vehicle.mass_kg"),
        ("vehicel.mass_kg", 1600, "did you mean vehicle"),
        ("clutch.wear.hgh.t_max_nm", 700, "did you mean clutch.wear.high"),
        ("vehicle.mass_kg", "heavy", "not a number"),
        ("vehicle.mass_kg", True, "not a number"),
        ("engine.idle_governor", 1, "not a bool"),
        ("integration.driveline_substep_ratio", 1.5, "not an integer"),
        ("vehicle.mass_kg", math.nan, "not finite"),
        ("engine.torque_lag_s", math.inf, "not finite"),
        ("vehicle.mass_kg", 0, "> 0"),
        ("vehicle.wheel_radius_m", -0.3, "> 0"),
        ("engine.torque_lag_s", -0.01, ">= 0"),
        ("driveline.efficiency", 1.2, "[0, 1]"),
        ("vehicle.grade_rad", 2.0, "pi/2"),
        ("actuator.line_pressure_pa", 3.2e9, "above 3.5e+07"),  # issue 11: 32 kbar was accepted
        ("driveline.gear_ratios", [3.6, 2.2], "2 values, the table has 5"),
        ("engine.drag_speed_rad_s", [0.0, 300.0, 100.0, 628.0, 733.0], "increasing"),
        ("vehicle", 1600, "not section.field"),
        ("vehicle.mass_kg.x", 1600, "no sub-fields"),
    ],
)
def test_bad_override_is_one_line_naming_the_key(params, key, value, needle):
    with pytest.raises(OverrideError) as exc:
        apply_overrides(params, {key: value}, "--set")
    msg = str(exc.value)
    assert msg.startswith(f"--set: {key}: ") and "\n" not in msg and needle in msg, msg
    assert ";" in msg  # ... and the fix


def test_signed_fields_and_zero_lag_are_accepted(params):
    q = apply_overrides(params, {"vehicle.grade_rad": -0.08, "engine.torque_lag_s": 0.0}, "--set")
    assert (q.vehicle.grade_rad, q.engine.torque_lag_s) == (-0.08, 0.0)


def test_parse_set_takes_toml_values():
    got = parse_set(["a.b=1600", "a.c = true", "a.d=[1, 2.5]", "a.e=nan", "a.f=word"])
    assert got["a.b"] == 1600 and got["a.c"] is True and got["a.d"] == [1, 2.5]
    assert math.isnan(got["a.e"]) and got["a.f"] == "word"
    with pytest.raises(OverrideError, match="not KEY=VALUE"):
        parse_set(["vehicle.mass_kg"])


def _scenario(tmp_path, plant_table: str):
    path = tmp_path / "variant.toml"
    path.write_text(Path(load_scenario("launch_1_2").source).read_text() + "\n" + plant_table)
    return path


def test_scenario_plant_table_then_set_wins(tmp_path):
    path = _scenario(tmp_path, '[plant]\n"vehicle.mass_kg" = 1600\n"engine.torque_lag_s" = 0.08\n')
    sc = load_scenario(path)
    assert dict(sc.plant) == {"vehicle.mass_kg": 1600, "engine.torque_lag_s": 0.08}
    pl = Plant.create(scenario=str(path))
    assert pl.p[pa.P_MASS] == 1600.0 and pl.p[pa.P_TAU_E] == 0.08
    pl = Plant.create(scenario=str(path), overrides={"vehicle.mass_kg": 1700})
    assert pl.p[pa.P_MASS] == 1700.0 and pl.p[pa.P_TAU_E] == 0.08
    assert pl.overrides == {"vehicle.mass_kg": 1700, "engine.torque_lag_s": 0.08}


def test_override_beats_the_scenario_grade(tmp_path):
    path = _scenario(tmp_path, "")
    text = path.read_text().replace("[initial]", "grade_rad = 0.05\n\n[initial]", 1)
    path.write_text(text)
    assert Plant.create(scenario=str(path)).params.vehicle.grade_rad == 0.05
    assert Plant.create(scenario=str(path), overrides={"vehicle.grade_rad": 0.02}).params.vehicle.grade_rad == 0.02


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ('[plant]\n"vehicle.mas_kg" = 1600\n', "vehicle.mas_kg: unknown field"),
        ("[plant.vehicle]\nmass_kg = 1600\n", 'quote the dotted key under [plant], e.g. "vehicle.mass_kg"'),
        ("[plant]\nvehicle.mass_kg = 1600\n", "nested table"),
        ('[plant]\n"vehicle.mass_kg" = -1\n', "> 0"),
    ],
)
def test_bad_scenario_plant_table_is_one_line(tmp_path, table, needle):
    path = _scenario(tmp_path, table)
    with pytest.raises(ValueError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert str(path) in msg and needle in msg and "\n" not in msg, msg
