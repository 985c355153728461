"""Driver scenarios: shipped files, pedal profile, shift rules, shift request held until the gear changes."""

from __future__ import annotations

import pytest

from plant_emulator import Plant
from plant_emulator.scenario import Driver, ShiftRule, available_scenarios, load_scenario, scenarios_dir
from tests.plant.plant_helpers import make_scenario


def test_shipped_scenarios():
    names = set(available_scenarios())
    assert {"default", "pedal30", "pedal50", "pedal70", "launch_1_2"} <= names
    for n in ("default", "pedal30", "pedal50", "pedal70"):
        sc = load_scenario(n)
        assert [r.from_gear for r in sc.shifts] == [1, 2, 3, 4] and all(r.direction == 1 for r in sc.shifts)
        assert sc.initial.vehicle_speed_m_s == 0.0 and sc.initial.gear == 1
        assert sc.pedal(0.0) == 0.0
    peds = [load_scenario(n).pedal(10.0) for n in ("pedal30", "default", "pedal50", "pedal70")]
    assert peds == pytest.approx([0.3, 0.4, 0.5, 0.7])
    shift = [load_scenario(n).shifts[0].above_speed_rad_s for n in ("pedal30", "default", "pedal50", "pedal70")]
    assert shift == sorted(shift)  # a harder-pressing driver shifts later
    assert 6.0 <= load_scenario("launch_1_2").duration_s <= 8.0


def test_bad_scenario_is_one_line_error(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_scenario("no-such-scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = 1\n")
    with pytest.raises(ValueError, match="pedal: missing"):
        load_scenario(bad)


GOOD = """name = "t"
duration_s = 2.0
[initial]
gear = 1
[pedal]
time_s = [0.0, 0.5]
value = [0.0, 0.4]
[[shift]]
from_gear = 1
at_time_s = 1.0
"""


@pytest.mark.parametrize(
    ("old", "new", "names"),
    [
        ("duration_s = 2.0", "duration_s = nan", "duration_s: nan must be a finite number of seconds > 0"),
        ("duration_s = 2.0", "duration_s = inf", "duration_s: inf must be"),
        ("duration_s = 2.0", "duration_s = 0", "duration_s: 0 must be"),
        ("duration_s = 2.0", "duration_s = -3.0", "duration_s: -3.0 must be"),
        ("duration_s = 2.0", 'duration_s = "long"', "duration_s: 'long' must be"),
        ("[initial]\ngear = 1", '[initial]\ngear = "first"', "[initial]: gear: 'first' is not a number"),
        ("[initial]\ngear = 1", "[initial]\ngear = 1.5", "[initial]: gear: 1.5 is not a whole number"),
        ("[initial]\ngear = 1", "[initial]\ngera = 1", "[initial]: gera: unknown key; did you mean gear?"),
        ("[initial]\ngear = 1", "[initial]\nclutch_position_m = 3.2", "clutch_position_m: 3.2 is outside [0.0, 0.03]"),
        ("at_time_s = 1.0", 'at_time_s = "soon"', "[[shift]] 0: at_time_s: 'soon' is not a number"),
        ("from_gear = 1", "from_gear = 9", "[[shift]] 0: from_gear: 9 is outside [1, 5]"),
        ("from_gear = 1", "from_gear = 5", "from_gear 5 and direction 1 go to gear 6"),
        ("at_time_s = 1.0", "", "[[shift]] 0: no trigger"),
        ("time_s = [0.0, 0.5]", "time_s = [0.5, 0.0]", "time_s[1] = 0.0 comes before time_s[0] = 0.5"),
        ("value = [0.0, 0.4]", "value = [0.0, 40]", "[pedal]: value[1]: 40 is outside [0.0, 1.0]"),
        ("value = [0.0, 0.4]", "value = [0.0]", "time_s and value must be lists of the same length"),
        ('name = "t"', 'name = "t"\nduraton_s = 3', "duraton_s: unknown key; did you mean duration_s?"),
        ("[[shift]]", "[brake]\ntime_s = [0.0]\nvalue = [1.5]\n[[shift]]", "[brake]: value[0]: 1.5 is outside"),
        ("[[shift]]", "[brake]\ntime_s = [0.0]\nvalue = [0.3]\nhill = true\n[[shift]]", "hill: unknown key"),
        (
            "[[shift]]",
            "[brake]\ntime_s = [0.0]\nvalue = [0.3]\nrelease_time_s = 0.3\n[[shift]]",
            "[brake]: release_time_s: only the hill-start driver uses it; add hill_start = true",
        ),
        (
            "[[shift]]",
            "[brake]\ntime_s = [0.0]\nvalue = [0.3]\nhill_start = true\nrelease_time_s = 0\n[[shift]]",
            "[brake]: release_time_s: 0 is outside",
        ),
    ],
)
def test_every_bad_value_is_one_line_naming_the_file_and_the_key(tmp_path, old, new, names):
    f = tmp_path / "s.toml"
    assert old in GOOD
    f.write_text(GOOD.replace(old, new))
    with pytest.raises(ValueError) as exc:
        load_scenario(f)
    msg = str(exc.value)
    assert "\n" not in msg and str(f) in msg and names in msg, msg


def test_hill_start_false_alone_is_the_plain_brake(tmp_path):
    # "hill_start = false" with no other hill key is what a user writes to switch the driver off: not an error
    f = tmp_path / "s.toml"
    f.write_text(GOOD.replace("[[shift]]", "[brake]\ntime_s = [0.0]\nvalue = [0.3]\nhill_start = false\n[[shift]]", 1))
    assert load_scenario(f).duration_s == 2.0


def test_the_good_file_of_those_cases_loads(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(GOOD)
    sc = load_scenario(f)
    assert sc.duration_s == 2.0 and sc.initial.gear == 1 and sc.shifts[0].at_time_s == 1.0


def test_pedal_piecewise_linear():
    sc = load_scenario("default")
    assert sc.pedal(0.65) == pytest.approx(0.2)


def test_shift_request_held_until_gear_changes():
    sc = make_scenario(shifts=(ShiftRule(from_gear=1, above_speed_rad_s=300.0), ShiftRule(from_gear=2, at_time_s=5.0)))
    d = Driver(sc)
    assert d.update(0.0, 310.0, 1, 100.0) is None and d.shift_request == 0  # clutch slipping: no request
    assert d.update(1.0, 310.0, 1, 310.0) is not None and d.shift_request == 1
    assert d.update(1.1, 200.0, 0, 200.0) is None and d.shift_request == 1  # out of gear: still held
    d.update(1.2, 200.0, 2, 200.0)
    assert d.shift_request == 0  # 2nd engaged: released
    assert d.update(4.0, 200.0, 2, 200.0) is None and d.shift_request == 0
    assert d.update(5.0, 200.0, 2, 200.0) is not None and d.shift_request == 1


def test_plant_reports_driver_in_measurements():
    pl = Plant.create(scenario="launch_1_2")
    assert pl.measurements().pedal == 0.0 and pl.measurements().shift_request == 0
    assert pl.measurements().gear == 1 and pl.truth()["omega_w"] == 0.0
    assert pl.truth()["omega_e"] == pytest.approx(pl.params.engine.idle_speed_rad_s)
    assert pl.truth()["T_c_char"] == 0.0  # clutch open at the start


def test_existing_scenarios_have_no_transport():
    for n in available_scenarios():
        if n != "launch_1_2_speed_burst":
            assert load_scenario(n).transport is None, n


def test_speed_burst_scenario_is_launch_1_2_plus_a_transport_burst():
    from dataclasses import replace

    from hilbus.bus.codec import Codec
    from hilbus.runtime.transport_model import FaultRule, TransportModel, TransportSpec

    sc, base = load_scenario("launch_1_2_speed_burst"), load_scenario("launch_1_2")
    assert sc.name == "launch_1_2_speed_burst"
    assert replace(sc, name=base.name, description=base.description, transport=None) == base
    assert sc.transport == TransportSpec(
        seed=1, delay_cycles=1, rules=(FaultRule("PLANT_Speeds", bursts=((5.063, 0.010),)),)
    )
    assert sc.transport.source.endswith("launch_1_2_speed_burst.toml")
    # valid for both nodes: the ECU receives PLANT_Speeds, the plant skips the rule
    ecu_model = TransportModel.from_codec(sc.transport, Codec("ECU"))
    assert ecu_model.counts["PLANT_Speeds"]["received"] == 0
    TransportModel.from_codec(sc.transport, Codec("PLANT"))


@pytest.mark.slow
def test_speed_burst_lies_mid_slip_of_the_1_2_engagement():
    """The burst window is inside GEAR_IN .. LOCKUP of the 1-2 upshift, the ECU closing the slipping clutch
    (in-process closed loop, no bus: the timing the scenario comment was derived from)."""
    from amt_hil.closed_loop import run_closed_loop
    from hilbus.contract.signals import Phase

    ((start, duration),) = load_scenario("launch_1_2_speed_burst").transport.rules[0].bursts
    res = run_closed_loop("launch_1_2", "new")
    gear_in = next(e.t for e in res.events if e.kind == "GEAR_IN" and e.detail["gear"] == 2)
    lockup = next(e.t for e in res.events if e.kind == "LOCKUP" and e.t > gear_in)
    assert gear_in < start and start + duration < lockup
    phase_at_start = [p for t, p in res.phases if t <= start][-1]
    assert Phase(phase_at_start) == Phase.SLIPPING_CLOSING


def test_bad_transport_table_in_scenario_is_one_line_error(tmp_path):
    src = scenarios_dir() / "launch_1_2.toml"
    bad = tmp_path / "bad_transport.toml"
    bad.write_text(
        src.read_text() + '\n[transport]\n[[transport.rule]]\nmessage = "PLANT_Speeds"\ndrop_probability = 1.5\n'
    )
    with pytest.raises(ValueError) as exc:
        load_scenario(bad)
    msg = str(exc.value)
    assert "\n" not in msg and str(bad) in msg and "rule[0].drop_probability = 1.5 must be in [0, 1]" in msg
    typo = tmp_path / "typo_transport.toml"
    typo.write_text(src.read_text() + "\n[transport]\nsed = 1\n")
    with pytest.raises(ValueError, match="unknown key 'sed'"):
        load_scenario(typo)
    # an unknown top-level key is an error too now (issue 11), naming the key
    other = tmp_path / "other.toml"
    other.write_text(src.read_text().replace("duration_s = 8.0", "duration_s = 8.0\nnot_a_key = 1"))
    with pytest.raises(ValueError, match="not_a_key: unknown key"):
        load_scenario(other)


def test_hill_start_driver_lets_the_brake_go_once_the_driveline_holds_the_car():
    """The brake is held while the accelerator is off or the wheel torque is short of the grade's holding
    torque; from the first cycle it reaches it, the foot comes off linearly over release_time_s, for good."""
    sc = load_scenario("hill_start")
    hs = sc.hill_start
    assert hs is not None and sc.uses_brake and sc.brake(0.0) == 0.3
    d = Driver(sc)
    assert d.brake(0.4, 0.0, 1000.0, 329.0) == 0.3  # accelerator not pressed: held
    assert d.brake(0.6, 0.2, 200.0, 329.0) == 0.3  # pulling, but less than the grade needs: held
    assert d.brake(0.7, 0.3, 330.0, 329.0) == 0.3  # reaches it: letting go starts now
    assert d.brake(0.7 + 0.5 * hs.release_time_s, 0.4, 100.0, 329.0) == pytest.approx(0.15)  # no way back
    assert d.brake(0.7 + hs.release_time_s, 0.4, 0.0, 329.0) == 0.0
    assert d.brake(5.0, 0.0, 0.0, 329.0) == 0.0
    assert not load_scenario("default").uses_brake and load_scenario("default").hill_start is None
