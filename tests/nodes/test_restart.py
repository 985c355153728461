"""Killing the ECU process mid-drive and starting it again, two processes on the udp bus.

Lockstep: the plant keeps offering the open step; the new ECU (alive counters from 0, fresh state) is
taken at the next complete step and the drive finishes, bit for bit deterministic from there on in
simulated time. Realtime: the plant's drivers hold the last command for the command-loss time, then
de-energise (logged), and the restarted ECU takes the car back from what it measures, without a stall.
Only end states and event order are judged, never the host's timing.
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.nodes.nodetools import popen

pytestmark = pytest.mark.slow
KILL_AT_STEP = 7000  #: 7 s into the default drive: engaged in 2nd (6.2 s .. the 2-3 request at ~9.7 s)
DURATION_S = 16.0


def _rows(truth: Path) -> int:
    try:
        with truth.open("rb") as f:
            return sum(1 for _ in f) - 1
    except OSError:
        return 0


def _drive_with_a_restart(udp_bus: str, mode: str, out: Path) -> tuple[subprocess.Popen, list[str]]:
    common = ["--bus", udp_bus, "--mode", mode]
    plant = popen(
        "plant_emulator.cli",
        "run",
        *common,
        "--scenario",
        "default",
        "--duration",
        f"{DURATION_S:g}",
        "--report",
        str(out),
        "--timeout",
        "60",
    )
    ecu = popen("ecu.cli", "run", *common)
    deadline = time.monotonic() + 120
    try:
        while _rows(out / "truth.csv") < KILL_AT_STEP and time.monotonic() < deadline and plant.poll() is None:
            time.sleep(0.05)
        assert plant.poll() is None, "the plant ended before the kill"
        ecu.kill()  # SIGKILL: no chance to say goodbye
        ecu.wait(timeout=10)
        time.sleep(0.3)
        ecu = popen("ecu.cli", "run", *common)
        plant_out, plant_err = plant.communicate(timeout=180)
    finally:
        if plant.poll() is None:
            plant.kill()
        ecu.send_signal(signal.SIGINT)
        ecu_out, _ = ecu.communicate(timeout=30)
    assert plant.returncode == 0, plant_err[-2000:] + plant_out[-2000:]
    return plant, [plant_out, ecu_out]


def _events(out: Path) -> list[tuple[float, str, str]]:
    with (out / "events.csv").open() as f:
        return [(float(r["t_s"]), r["kind"], r["detail"]) for r in csv.DictReader(f)]


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_the_ecu_killed_mid_drive_and_started_again_takes_the_car_back(udp_bus, tmp_path, mode):
    _, (plant_out, ecu_out) = _drive_with_a_restart(udp_bus, mode, tmp_path)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["plant_steps"] == round(DURATION_S / 1e-3)
    events = _events(tmp_path)
    assert not [e for e in events if e[1] == "STALL"]
    kpis = {k["name"]: k for k in run["kpis"]}
    assert kpis["N-1"]["complete"] and kpis["1-2"]["complete"]
    # the new ECU drives: it reports itself engaged or shifting, with no fault, at the end of the run
    assert run["ecu"]["status_received"] and run["ecu"]["faults"] == 0 and run["ecu"]["phase"] != "FAULT"
    actuation = [(t, kind) for t, kind, detail in events if detail.startswith("ECU_Actuation")]
    if mode == "realtime":
        # the restart takes longer than the command-loss time: held, then de-energised, then back
        kinds = [k for _, k in actuation]
        assert "COMMANDS_LOST" in kinds
        i = kinds.index("COMMANDS_LOST")
        assert kinds[i - 1] == "COMMANDS_LATE" and "COMMANDS_BACK" in kinds[i:]
        assert actuation[i][0] > KILL_AT_STEP * 1e-3 - 1.0
    else:
        # in lockstep simulated time waits for the new ECU: its start (one frame of every plant message, the
        # 10 ms ones included) costs at most 10 steps, well inside the command-loss time
        assert "COMMANDS_LOST" not in [k for _, k in actuation]
        assert run["protocol"].get("resends", 0) >= 1
    assert "Traceback" not in plant_out + ecu_out
