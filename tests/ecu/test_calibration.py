"""Calibration file: the shipped one loads; malformed ones fail with a one-line message."""

import tomllib

import pytest

from ecu.calibration import DEFAULT_PATH, CalibrationError, calibration_from_dict, load_calibration
from ecu.clutch_map import InverseMap, nominal_torque


def test_shipped_calibration_loads_with_per_gear_tables():
    cal = load_calibration()
    assert len(cal.clutch_speed_loop.kp) == 5
    assert cal.cycle.dt == 1e-3
    # clutch-side inertia grows with the gear (vehicle reflected through a smaller ratio)
    assert list(cal.model.J_clutch_side) == sorted(cal.model.J_clutch_side)


def test_inverse_characteristic_round_trips():
    cal = load_calibration()
    inv = InverseMap.from_clutch(cal.clutch)
    for tq in (1.0, 20.0, 100.0, 250.0):
        for shift in (0.0, -0.004):
            x = inv.position(tq, shift)
            assert nominal_torque(cal.clutch, x, shift) == pytest.approx(tq, rel=1e-6)
    assert inv.kiss == pytest.approx(cal.clutch.kiss_initial)


def _raw():
    with open(DEFAULT_PATH, "rb") as fh:
        return tomllib.load(fh)


def test_wrong_table_length_is_rejected():
    raw = _raw()
    raw["clutch_speed_loop"]["kp"] = [1.0, 2.0]
    with pytest.raises(CalibrationError, match=r"\[clutch_speed_loop\]\.kp needs 5 values"):
        calibration_from_dict(raw)


def test_missing_key_and_missing_file_are_one_line_errors(tmp_path):
    raw = _raw()
    del raw["phases"]["lock_window"]
    with pytest.raises(CalibrationError, match="missing lock_window"):
        calibration_from_dict(raw)
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[cycle\n")
    with pytest.raises(CalibrationError) as ei:
        load_calibration(bad)
    assert "\n" not in str(ei.value)


@pytest.mark.parametrize(
    "key, value",
    [
        ("omega_e_noise", 0.0),
        ("omega_c_noise", -0.1),
        ("open_window", 0.002),
        ("lock_sigmas", -1.0),
        ("lock_window", 0.002),
    ],
)
def test_a_window_test_that_could_never_pass_is_refused(key, value):
    raw = _raw()
    raw["phases"][key] = value
    with pytest.raises(CalibrationError, match="open_window >= 3 cycles"):
        calibration_from_dict(raw)


def test_nominal_offset_shifts_curve_and_kiss():
    cal = load_calibration()
    off = cal.with_nominal_offset(0.002)
    assert off.clutch.kiss_initial == pytest.approx(cal.clutch.kiss_initial + 0.002)
    assert nominal_torque(off.clutch, 0.013, 0.0) == pytest.approx(nominal_torque(cal.clutch, 0.011, 0.0))


def test_zero_handover_time_is_rejected():
    raw = _raw()
    raw["engine"]["handover_time"] = 0.0
    with pytest.raises(CalibrationError, match="handover_time"):
        calibration_from_dict(raw)


def test_every_calibration_value_names_its_source():
    """[sources] gives each value of the shipped calibration one of the documented kinds, and names no
    value that does not exist (a renamed key would otherwise keep a stale source)."""
    raw = tomllib.loads(DEFAULT_PATH.read_text())
    sources = raw.pop("sources")
    kinds = {"nominal", "design", "learned", "contract"}
    values = {(s, k) for s, table in raw.items() for k in table}
    named = {(s, k) for s, table in sources.items() for k in table}
    assert values - named == set(), "values without a source"
    assert named - values == set(), "sources of values that do not exist"
    assert {v for table in sources.values() for v in table.values()} <= kinds
    assert sources["clutch"]["kiss_initial"] == "learned"  # the ECU's own measurement replaces it


@pytest.mark.parametrize(
    ("section", "key", "value", "names"),
    [
        ("position_loop", "kp", "nan", "[position_loop].kp must be finite"),
        ("estimator", "tau", "inf", "[estimator].tau must be finite"),
        ("cycle", "slow_every", "0", "[cycle].slow_every must be a whole number >= 1"),
        ("engine_speed_loop", "ki", "-0.5", "[engine_speed_loop].ki must be >= 0"),
    ],
)
def test_a_value_that_cannot_work_is_one_line_naming_the_file_and_the_key(tmp_path, section, key, value, names):
    """NaN, infinite, a zero task divider or a negative feedback gain: refused at load, not met as a crash
    or a runaway loop mid-drive."""
    lines = DEFAULT_PATH.read_text().splitlines()
    start = lines.index(f"[{section}]")
    i = next(i for i in range(start + 1, len(lines)) if lines[i].split("=")[0].strip() == key)
    lines[i] = f"{key} = {value}"
    bad = tmp_path / "cal.toml"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(CalibrationError) as exc:
        load_calibration(bad)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"calibration file {bad}: ") and names in msg, msg
