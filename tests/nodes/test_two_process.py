"""Two processes on the host-local udp bus: the main job (tools/hil_run.py) is bit-identical to the
one-process virtual-bus run, every frame of its log checks out against dbc/amt.dbc, and in realtime
mode each message is sent at its GenMsgCycleTime. (The same bit-identity on a real SocketCAN vcan0 is
tests/vcan/test_vcan_lockstep.py::test_kpis_equal_the_virtual_bus_run, run inside tools/vcan-vm by CI.)"""

from __future__ import annotations

import hashlib
import itertools
import json
import statistics
import subprocess
import sys
import time
from collections import defaultdict

import cantools
import pytest

from ecu import Ecu
from hilbus.bus.interface import open_bus
from plant_emulator import Plant
from tests.e2e_oracle import p11_crc
from tests.nodes.nodetools import REPO, cli, popen, read_candump
from tests.nodes.pairs import run_lockstep_pair

DBC = REPO / "dbc" / "amt.dbc"
SCENARIO = "launch_1_2"


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _role(msg, role: str) -> str:
    """The signal whose DBC SigType attribute is ``role``."""
    for sig in msg.signals:
        attr = sig.dbc.attributes.get("SigType") if sig.dbc else None
        if attr is not None and attr.definition.choices[attr.value] == role:
            return sig.name
    raise AssertionError(f"{msg.name} has no {role} signal")


@pytest.fixture(scope="module")
def main_job(tmp_path_factory):
    out = tmp_path_factory.mktemp("hil-run")
    proc = subprocess.run(
        [sys.executable, str(REPO / "tools" / "hil_run.py"), "--scenario", SCENARIO, "--out", str(out)],
        check=False,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "hil_run: both nodes up" in proc.stderr  # progress goes to stderr, the results to stdout
    return out, proc.stdout


@pytest.fixture(scope="module")
def virtual_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("virtual") / "truth.csv"
    plant = Plant.create(clutch="new", scenario=SCENARIO)
    n = round(plant.scenario.duration_s / 1e-3)
    pb, eb = open_bus("virtual:two-process-ref"), open_bus("virtual:two-process-ref")
    try:
        pr, *_ = run_lockstep_pair(plant, Ecu.create(), pb, eb, n, csv_path=path)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0
    return path


def test_main_job_prints_kpis_and_writes_the_run_folder(main_job):
    out, stdout = main_job
    assert "N-1" in stdout and "1-2" in stdout and "E_d" in stdout
    written = ("bus.log", "truth.csv", "events.csv", "kpi.csv", "kpi.json", "runinfo.json", "runinfo-plant.json")
    for name in (*written, "ecu.csv", "runinfo-ecu.json", "report.md", "shift_N-1.png", "shift_1-2.png"):
        assert (out / name).stat().st_size > 0, name  # the ECU's signals (ecu run --report) and the report
    assert "ECU signals from: ecu.csv" in (out / "report.md").read_text()  # its references are plotted
    info = json.loads((out / "runinfo.json").read_text())
    assert info["mode"] == "lockstep" and info["bus"].startswith("udp:")
    assert info["dbc"]["sha256"] == _sha(DBC)
    assert info["scenario"]["sha256"] == _sha(REPO / "plant_emulator" / "data" / "scenarios" / f"{SCENARIO}.toml")
    assert info["calibration"]["sha256"] == _sha(REPO / "ecu" / "data" / "calibration.toml")


def test_two_processes_on_udp_are_bit_identical_to_the_virtual_bus(main_job, virtual_csv):
    out, _ = main_job
    assert _sha(out / "truth.csv") == _sha(virtual_csv)
    assert len((out / "truth.csv").read_text().splitlines()) == 8000 + 2  # header, t_0 .. t_N


def test_every_frame_decodes_counters_advance_crcs_verify(main_job):
    out, _ = main_job
    db = cantools.database.load_file(str(DBC), strict=True)
    frames = read_candump(out / "bus.log")
    assert len(frames) > 8000 * 5
    last: dict[int, bytes] = {}
    advanced = defaultdict(int)
    for ts, ident, data, _ in frames:
        msg = db.get_message_by_frame_id(ident)
        assert len(data) == msg.length
        values = msg.decode(data, decode_choices=False)  # raises on a frame that does not fit the DBC
        data_id = int(msg.dbc.attributes["E2EDataID"].value)
        assert data[0] == p11_crc(data, data_id), msg.name
        assert abs(ts * 1000 - round(ts * 1000)) < 1e-6  # lockstep: stamped with the step time
        counter = data[1] & 0x0F
        assert counter <= 14 and values[_role(msg, "MessageCounter")] == counter
        if ident in last:
            if data == last[ident]:
                continue  # a lockstep resend: same bytes, same counter
            assert counter == ((last[ident][1] & 0x0F) + 1) % 15, f"{msg.name} at {ts}"
            advanced[ident] += 1
        last[ident] = data
    assert {db.get_message_by_frame_id(i).name for i in advanced} == {m.name for m in db.messages}


def test_realtime_send_periods_match_the_dbc_cycle_times(udp_bus, tmp_path):
    log = tmp_path / "rt.log"
    ecu = popen("ecu.cli", "run", "--bus", udp_bus, "--mode", "realtime")  # stopped below with SIGINT
    try:
        plant = cli(
            "plant_emulator.cli",
            "run",
            "--bus",
            udp_bus,
            "--mode",
            "realtime",
            "--scenario",
            SCENARIO,
            "--duration",
            "2",
            "--log",
            str(log),
            "--timeout",
            "10",
            timeout=60,
        )
    finally:
        ecu.send_signal(subprocess.signal.SIGINT)
        ecu.communicate(timeout=20)
    assert plant.returncode == 0, plant.stderr
    db = cantools.database.load_file(str(DBC))
    stamps = defaultdict(list)
    for ts, ident, _, _ in read_candump(log):
        stamps[ident].append(ts)
    checked = 0
    for msg in db.messages:
        if not msg.cycle_time:
            continue
        ts = stamps[msg.frame_id]
        assert len(ts) > 0.5 * 2.0 / (msg.cycle_time / 1000), msg.name  # half of what 2 s send, at least
        period = statistics.median(b - a for a, b in itertools.pairwise(ts))
        assert abs(period - msg.cycle_time / 1000) <= 0.1 * msg.cycle_time / 1000, f"{msg.name}: {period}"
        checked += 1
    assert checked == sum(1 for m in db.messages if m.cycle_time)


def test_ctrl_c_on_the_main_job_stops_both_nodes_with_complete_logs(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, str(REPO / "tools" / "hil_run.py"), "--out", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    truth = tmp_path / "truth.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not truth.exists() or truth.stat().st_size < 100_000):
        time.sleep(0.1)
    proc.send_signal(subprocess.signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "stopped by Ctrl-C" in out, err
    assert "Traceback" not in out + err
    rows = truth.read_text().splitlines()
    assert len(rows) > 100 and len({len(r.split(",")) for r in rows}) == 1
    frames = read_candump(tmp_path / "bus.log")
    assert len([f for f in frames if f[1] == 0x7F0]) >= len(rows) - 1
    assert "plant-emulator: stopped" in (tmp_path / "plant-console.txt").read_text()
