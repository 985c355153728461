"""Bad input gives one line on stderr and exit 2, a missing peer one line and exit 3 (hilbus.exit_codes), and
neither loses anything; Ctrl-C is a clean exit 0."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from hilbus.exit_codes import EXIT_FAILED, EXIT_PEER, EXIT_USAGE
from tests.nodes.nodetools import cli, popen, read_candump


def _one_line_error(proc, *needles: str, code: int = EXIT_USAGE) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stdout[-500:], proc.stderr)
    err = proc.stderr.strip()
    assert "Traceback" not in proc.stderr and len(err.splitlines()) == 1, proc.stderr
    for needle in needles:
        assert needle.lower() in err.lower(), err
    return err


@pytest.mark.parametrize("module", ["ecu.cli", "plant_emulator.cli"])
def test_help_everywhere(module):
    for args in ([], ["run"], ["doctor"]):
        proc = cli(module, *args, "--help", timeout=30)
        assert proc.returncode == 0 and "usage:" in proc.stdout


def test_bad_usage_is_one_line():
    _one_line_error(cli("ecu.cli", "run", "--mode", "fast"), "--mode")
    _one_line_error(cli("plant_emulator.cli", "run", "--clutch", "worn"), "--clutch")
    _one_line_error(cli("ecu.cli"), "run,doctor")


@pytest.mark.parametrize("module", ["ecu.cli", "plant_emulator.cli"])
def test_unknown_bus(module):
    _one_line_error(cli(module, "run", "--bus", "nosuchbus"), "unknown bus", "udp")


def test_missing_vcan0():
    channel = "vcan0" if not Path("/sys/class/net/vcan0").exists() else "vcan97"
    err = _one_line_error(cli("ecu.cli", "run", "--bus", channel), channel)
    assert "ip link add" in err or "modprobe" in err  # the fix is in the line


def test_unreadable_and_invalid_dbc(tmp_path):
    _one_line_error(cli("ecu.cli", "run", "--bus", "virtual", "--dbc", str(tmp_path / "missing.dbc")), "not found")
    bad = tmp_path / "bad.dbc"
    bad.write_text('VERSION ""\nBO_ 256 Broken: 8 NOBODY\n SG_ X : 0|99@1+ (1,0) [0|1] "" ECU\n')
    _one_line_error(cli("plant_emulator.cli", "run", "--bus", "virtual", "--dbc", str(bad)), "dbc")


@pytest.mark.parametrize("module", ["ecu.cli", "plant_emulator.cli"])
def test_a_dbc_missing_a_contract_signal_is_refused_by_both_nodes(module, tmp_path):
    """Issue 11: `grep -v EngineSpeed dbc/amt.dbc` was a KeyError traceback in the ECU and silently accepted
    by the plant; now both name the file, the message and the signal, exit 2, before opening the bus."""
    from hilbus.bus.dbc import DEFAULT_DBC

    dbc = tmp_path / "no_engine_speed.dbc"
    dbc.write_text("".join(line for line in DEFAULT_DBC.read_text().splitlines(True) if "EngineSpeed" not in line))
    _one_line_error(cli(module, "run", "--bus", "virtual", "--dbc", str(dbc)), str(dbc), "PLANT_Speeds", "EngineSpeed")


def test_bad_scenario_and_calibration(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = [unclosed\n")
    _one_line_error(cli("plant_emulator.cli", "run", "--bus", "virtual", "--scenario", str(bad)), "scenario")
    _one_line_error(
        cli("plant_emulator.cli", "run", "--bus", "virtual", "--scenario", "no_such_scenario"),
        "no_such_scenario",
    )
    _one_line_error(cli("ecu.cli", "run", "--bus", "virtual", "--calibration", str(bad)), "calibration")


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_plant_alone_reports_the_missing_ecu_and_keeps_its_log(udp_bus, tmp_path, mode):
    log = tmp_path / "alone.log"
    proc = cli(
        "plant_emulator.cli",
        "run",
        "--bus",
        udp_bus,
        "--mode",
        mode,
        "--timeout",
        "1",
        "--log",
        str(log),
        "--report",
        str(tmp_path),
    )
    _one_line_error(proc, "no ECU", "ecu run", code=EXIT_PEER)
    frames = read_candump(log)  # every line parses: the log is complete
    assert frames and log.read_text().endswith("\n")
    assert (tmp_path / "runinfo-plant.json").exists()


def test_ecu_alone_reports_the_missing_plant(udp_bus, tmp_path):
    proc = cli(
        "ecu.cli",
        "run",
        "--bus",
        udp_bus,
        "--mode",
        "lockstep",
        "--timeout",
        "2.5",
        "--log",
        str(tmp_path / "ecu.log"),
    )
    _one_line_error(proc, "no plant", "plant-emulator run", code=EXIT_PEER)
    assert "waiting for the plant" in proc.stdout  # said while it waited, before giving up
    assert (tmp_path / "ecu.log").exists() and (tmp_path / "runinfo-ecu.json").exists()


def test_ctrl_c_stops_both_nodes_cleanly_with_complete_logs(udp_bus, tmp_path):
    """SIGINT is a clean stop: exit 0, the bus log and the true-state CSV end on a complete record."""
    ecu = popen("ecu.cli", "run", "--bus", udp_bus, "--mode", "lockstep", "--log", str(tmp_path / "ecu.log"))
    plant = popen(
        "plant_emulator.cli",
        "run",
        "--bus",
        udp_bus,
        "--mode",
        "lockstep",
        "--log",
        str(tmp_path / "bus.log"),
        "--report",
        str(tmp_path),
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (
        not (tmp_path / "truth.csv").exists() or (tmp_path / "truth.csv").stat().st_size < 50_000
    ):
        time.sleep(0.1)
    plant.send_signal(signal.SIGINT)
    p_out, p_err = plant.communicate(timeout=30)
    ecu.send_signal(signal.SIGINT)
    e_out, e_err = ecu.communicate(timeout=30)
    assert plant.returncode == 0 and ecu.returncode == 0, (p_err, e_err)
    assert "Traceback" not in p_err + e_err
    rows = (tmp_path / "truth.csv").read_text().splitlines()
    assert len(rows) > 100 and len({len(r.split(",")) for r in rows}) == 1
    frames = read_candump(tmp_path / "bus.log")
    steps = [f for f in frames if f[1] == 0x7F0]
    assert len(steps) >= len(rows) - 1
    assert read_candump(tmp_path / "ecu.log")
    assert (tmp_path / "kpi.csv").exists() and (tmp_path / "events.csv").exists()


@pytest.mark.parametrize("module", ["ecu.cli", "plant_emulator.cli"])
def test_doctor_probes_the_host(module):
    proc = cli(module, "doctor", timeout=30)
    assert proc.returncode in (0, 2)
    for probe in ("AF_CAN socket", "vcan0 interface", "udp_multicast loopback"):
        assert probe in proc.stdout
    udp_ok = "ok  udp_multicast loopback" in proc.stdout
    assert (proc.returncode == 0) == (udp_ok or "ok  vcan0" in proc.stdout)
    if udp_ok:
        assert "--bus udp:" in proc.stdout or "--bus vcan0" in proc.stdout


def test_ctrl_c_on_a_node_waiting_alone_is_a_clean_exit(udp_bus, tmp_path):
    plant = popen(
        "plant_emulator.cli",
        "run",
        "--bus",
        udp_bus,
        "--mode",
        "realtime",
        "--log",
        str(tmp_path / "alone.log"),
        "--report",
        str(tmp_path),
    )
    log = tmp_path / "alone.log"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (not log.exists() or log.stat().st_size < 2000):
        time.sleep(0.1)
    plant.send_signal(signal.SIGINT)
    out, err = plant.communicate(timeout=30)
    assert plant.returncode == 0 and "Traceback" not in err, err
    assert read_candump(log) and log.read_text().endswith("\n")


@pytest.mark.parametrize("module", ["ecu.cli", "plant_emulator.cli"])
def test_impossible_realtime_settings_are_one_line(module, tmp_path):
    _one_line_error(cli(module, "run", "--bus", "virtual", "--rt-priority", "0"), "--rt-priority 0", "1..99")
    _one_line_error(cli(module, "run", "--bus", "virtual", "--cpu", "999"), "--cpu 999")
    _one_line_error(
        cli(module, "run", "--bus", "virtual", "--spin-us", "100", "--rt-priority", "10"), "--spin-us", "--rt-priority"
    )
    bad = tmp_path / "t.toml"
    bad.write_text("[transport]\nseed = 1\n[[transport.rule]]\nmessage = 'PLANT_Speeds'\ndrop_probability = 2.0\n")
    _one_line_error(cli(module, "run", "--bus", "virtual", "--transport", str(bad)), "drop_probability")


@pytest.mark.parametrize(
    ("module", "prefix"),
    [
        ("plant_emulator.cli", ["run", "--bus", "virtual"]),
        ("amt_hil.hil_run", []),
        ("plant_emulator.cli", ["demo"]),
        ("amt_hil.closed_loop", []),
    ],
)
def test_bad_set_is_one_line(module, prefix):
    err = _one_line_error(
        cli(module, *prefix, "--set", "vehicle.mas_kg=1600"), "--set: vehicle.mas_kg", "vehicle.mass_kg"
    )
    assert "did you mean" in err
    _one_line_error(cli(module, *prefix, "--set", "vehicle.mass_kg=nan"), "vehicle.mass_kg", "not finite")
    _one_line_error(cli(module, *prefix, "--set", "driveline.gear_ratios=[3.6, 2.2]"), "gear_ratios", "5")


def test_bad_scenario_plant_table_exits_2(tmp_path):
    bad = tmp_path / "variant.toml"
    bad.write_text('duration_s = 1.0\n[pedal]\ntime_s = [0.0]\nvalue = [0.0]\n[plant]\n"vehicle.mass_kg" = 0\n')
    _one_line_error(
        cli("plant_emulator.cli", "run", "--bus", "virtual", "--scenario", str(bad)),
        "[plant]",
        "vehicle.mass_kg",
        "> 0",
    )
    nested = tmp_path / "nested.toml"
    nested.write_text("duration_s = 1.0\n[pedal]\ntime_s = [0.0]\nvalue = [0.0]\n[plant.vehicle]\nmass_kg = 1600\n")
    _one_line_error(
        cli("plant_emulator.cli", "run", "--bus", "virtual", "--scenario", str(nested)), "quote the dotted key"
    )


def test_set_is_recorded_in_the_plant_runinfo_and_passed_on_by_hil_run(udp_bus, tmp_path):
    import json

    from amt_hil import hil_run

    sets = ["vehicle.mass_kg=1600", "engine.torque_lag_s=0.08"]
    proc = cli(
        "plant_emulator.cli",
        "run",
        "--bus",
        udp_bus,
        "--timeout",
        "1",
        "--report",
        str(tmp_path),
        *[a for s in sets for a in ("--set", s)],
    )
    _one_line_error(proc, "no ECU", code=EXIT_PEER)
    info = json.loads((tmp_path / "runinfo-plant.json").read_text())
    assert info["extra"]["plant_overrides"] == {"vehicle.mass_kg": 1600, "engine.torque_lag_s": 0.08}
    args = hil_run._parser().parse_args([a for s in sets for a in ("--set", s)])
    _, plant_cmd = hil_run._node_commands(args, tmp_path, "udp:239.0.0.1:5000")
    assert plant_cmd[-4:] == ["--set", sets[0], "--set", sets[1]]


@pytest.mark.parametrize(
    ("plant_rc", "ecu_rc", "job_rc"),
    [
        (EXIT_PEER, 0, EXIT_PEER),  # the plant gave up on the ECU
        (0, EXIT_PEER, EXIT_PEER),  # the ECU gave up on the plant
        (EXIT_USAGE, -9, EXIT_USAGE),  # a bad input of the plant; the ECU then killed
        (-9, 0, EXIT_FAILED),  # the plant killed by a signal: a runtime failure
        (0, 1, EXIT_FAILED),  # the ECU crashed
    ],
)
def test_hil_run_passes_on_the_nodes_failure(plant_rc, ecu_rc, job_rc):
    from amt_hil.hil_run import node_failure

    assert node_failure(plant_rc, ecu_rc) == job_rc
