"""Issue 11's bad-input list ("Tracebacks instead of one line", "Accepted silently"), each tried through a real
command line, in-process (``main(argv)``, as the entry points call it): exit 2 and one line on stderr naming
the file (or option) and the field. tests/nodes/test_cli_errors.py covers the bus, DBC, --set and
realtime options as subprocesses; this adds what the issue lists about scenarios, calibrations and
durations, and the absurd calibration gains."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pytest

from ecu.calibration import DEFAULT_PATH as CALIBRATION
from ecu.calibration import load_calibration

SCENARIO = (
    "duration_s = 8.0\n[pedal]\ntime_s = [0.0, 0.5]\nvalue = [0.0, 0.4]\n[[shift]]\nfrom_gear = 1\nat_time_s = 4.5\n"
)


def _main(module: str) -> Callable[[list[str]], int]:
    if module == "ecu":
        from ecu.cli import main
    elif module == "plant":
        from plant_emulator.cli import main
    elif module == "hil_run":
        from amt_hil.hil_run import main
    else:
        from amt_hil.closed_loop import main
    return main


def _run(capsys, module: str, argv: list[str]) -> tuple[int, str]:
    try:
        code = _main(module)(argv)
    except SystemExit as exc:  # argparse's own errors
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


def _scenario(tmp_path: Path, old: str, new: str) -> Path:
    assert old in SCENARIO
    path = tmp_path / "bad_scenario.toml"
    path.write_text(SCENARIO.replace(old, new))
    return path


def _calibration(tmp_path: Path, section: str, key: str, value: str) -> Path:
    """The shipped calibration with ``[section].key = value``."""
    text = CALIBRATION.read_text()
    head, _, rest = text.partition(f"[{section}]\n")
    assert rest, section
    line = re.search(rf"^{key} *=.*$", rest, flags=re.M)
    assert line is not None, key
    path = tmp_path / "bad_calibration.toml"
    path.write_text(head + f"[{section}]\n" + rest[: line.start()] + f"{key} = {value}" + rest[line.end() :])
    return path


#: (case, scenario text replaced: old, new, the field the message must name)
SCENARIO_CASES = [
    ("duration nan", "duration_s = 8.0", "duration_s = nan", "duration_s"),
    ("duration inf", "duration_s = 8.0", "duration_s = inf", "duration_s"),
    ("duration 0", "duration_s = 8.0", "duration_s = 0.0", "duration_s"),
    ("duration < 0", "duration_s = 8.0", "duration_s = -3.0", "duration_s"),
    ("gear first", "[pedal]", '[initial]\ngear = "first"\n[pedal]', "gear"),
    ("at_time_s soon", "at_time_s = 4.5", 'at_time_s = "soon"', "at_time_s"),
    ("from_gear 9", "from_gear = 1", "from_gear = 9", "from_gear"),
    ("pedal times not ascending", "time_s = [0.0, 0.5]", "time_s = [0.5, 0.0]", "time_s"),
    ("unknown top-level key", "duration_s = 8.0", "duration_s = 8.0\ndurration_s = 9.0", "durration_s"),
    ("chamber pressure 3.2e9 Pa", "[pedal]", "[initial]\nchamber_pressure_pa = 3.2e9\n[pedal]", "chamber_pressure_pa"),
    ("speed not a number", "[pedal]", '[initial]\nvehicle_speed_m_s = "fast"\n[pedal]', "vehicle_speed_m_s"),
    ("clutch beyond its travel", "[pedal]", "[initial]\nclutch_position_m = 0.5\n[pedal]", "clutch_position_m"),
]


@pytest.mark.parametrize(("case", "old", "new", "field"), SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
@pytest.mark.parametrize("module", ["plant", "closed_loop", "hil_run"])
def test_a_bad_scenario_is_one_line_naming_file_and_field(capsys, tmp_path, module, case, old, new, field):
    path = _scenario(tmp_path, old, new)
    argv = (
        ["--scenario", str(path), "--no-report"]
        if module != "plant"
        else ["run", "--bus", "virtual", "--timeout", "0.5", "--scenario", str(path)]
    )
    code, err = _run(capsys, module, argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (code, err)
    assert str(path) in err and field in err, err


#: (case, section, key, value, what the line must name besides the file)
CALIBRATION_CASES = [
    ("kp nan", "position_loop", "kp", "nan", ("[position_loop].kp", "finite")),
    ("kp 5e12", "position_loop", "kp", "5e12", ("[position_loop].kp", "1.6e+06")),
    ("kp negative", "position_loop", "kp", "-500.0", ("[position_loop].kp", ">= 0")),
    ("kp a string", "position_loop", "kp", '"big"', ("[position_loop].kp", "number")),
    ("slow_every 0", "cycle", "slow_every", "0", ("slow_every", ">= 1")),
    (
        "engine-speed kp absurd",
        "engine_speed_loop",
        "kp",
        "[6.0, 6.0, 9e3, 6.0, 6.0]",
        ("[engine_speed_loop].kp", "8.59e+03"),
    ),
    ("C3 ki absurd", "clutch_speed_loop", "ki", "[8.0, 20.0, 40.0, 70.0, 3e6]", ("[clutch_speed_loop].ki", "2.29e+06")),
    ("C4 kp absurd", "torque_loop", "kp", "0.1", ("[torque_loop].kp", "0.08")),
    ("synchro kp absurd", "synchro_loop", "kp", "800.0", ("[synchro_loop].kp", "764")),
    ("kiss-point gain 3", "kiss_point", "gain", "3.0", ("[kiss_point].gain", "(0, 1]")),
]


@pytest.mark.parametrize(
    ("case", "section", "key", "value", "needles"), CALIBRATION_CASES, ids=[c[0] for c in CALIBRATION_CASES]
)
@pytest.mark.parametrize("module", ["ecu", "closed_loop"])
def test_a_bad_calibration_is_one_line_naming_file_field_and_range(
    capsys, tmp_path, module, case, section, key, value, needles
):
    path = _calibration(tmp_path, section, key, value)
    argv = ["--calibration", str(path), "--no-report"]
    if module == "ecu":
        argv = ["run", "--bus", "virtual", "--timeout", "0.5", "--calibration", str(path)]
    code, err = _run(capsys, module, argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (code, err)
    assert str(path) in err and all(n in err for n in needles), err


def test_the_shipped_calibration_loads_and_the_gain_limits_follow_from_the_contract():
    """Independent figures: 1.6 A valve range over the contract's 1 um position step; 450 N*m of engine
    torque request over its 0.5 rpm speed step; the kiss-point gain's shipped 0.8 inside (0, 1]."""
    from ecu.calibration import gain_limits

    cal = load_calibration()
    limits = gain_limits(cal)
    assert limits[("position_loop", "kp")] == pytest.approx(1.6 / 1e-6)
    assert limits[("position_loop", "ki")] == pytest.approx(1.6 / 1e-6 / 1e-3)
    assert limits[("engine_speed_loop", "kp")] == pytest.approx(450.0 / (0.5 * 3.141592653589793 / 30.0))
    for (section, name), limit in limits.items():
        value = getattr(getattr(cal, section), name)
        assert max(value if isinstance(value, tuple) else (value,)) < limit / 100  # far inside, every loop


#: (case, command, argv, the option the line must name)
OPTION_CASES = [
    ("plant --duration inf", "plant", ["run", "--bus", "virtual", "--duration", "inf"], "--duration"),
    ("plant --duration 0", "plant", ["run", "--bus", "virtual", "--duration", "0"], "--duration"),
    ("plant --duration nan", "plant", ["run", "--bus", "virtual", "--duration", "nan"], "--duration"),
    ("hil_run --duration 0", "hil_run", ["--duration", "0"], "--duration"),
    ("closed_loop --duration 0", "closed_loop", ["--duration", "0"], "--duration"),
    ("ecu --duration -1", "ecu", ["run", "--bus", "virtual", "--duration", "-1"], "--duration"),
    ("ecu --timeout inf", "ecu", ["run", "--bus", "virtual", "--timeout", "inf"], "--timeout"),
]


@pytest.mark.parametrize(("case", "module", "argv", "option"), OPTION_CASES, ids=[c[0] for c in OPTION_CASES])
def test_a_bad_duration_or_timeout_is_one_line(capsys, case, module, argv, option):
    code, err = _run(capsys, module, argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (code, err)
    assert option in err, err
