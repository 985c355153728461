"""One real-SocketCAN run shared by the tests in this folder: ``ecu run`` and ``plant-emulator run`` as two
processes on vcan0 in lockstep (scenario launch_1_2), ``candump -L vcan0`` recording alongside, and
``cansend`` injecting an undefined frame and two frames with a wrong CRC while they run. The virtual-bus
reference runs in parallel (tests/vcan/vcan_reference.py). Skipped, with the reason, where vcan0 is missing."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from tests.vcan.vcan_helpers import CHANNEL, REPO, SCENARIO, SCENARIOS, VcanRun, bad_frames, vcan_problem, vcan_required

BASE_CYCLE_S = 1e-3  #: lockstep base step = the fastest GenMsgCycleTime in dbc/amt.dbc
NODE_TIMEOUT_S = 300  #: each node gives up when its peer is silent this long (start-up in a TCG VM is slow)
RUN_LIMIT_S = 600  #: the whole run must finish within this (else the fixture kills it and tests fail)
INJECT_AFTER_LINES = 4000  #: inject once candump has written this many frames (the run is well under way)
CAPTURE_STASH = pytest.StashKey[dict]()


def _bin(name: str) -> str:
    """An installed entry point next to this Python, else on PATH."""
    local = Path(sys.executable).with_name(name)
    return str(local) if local.exists() else (shutil.which(name) or name)


def _lines(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            return sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 16), b""))
    except FileNotFoundError:
        return 0


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, wait_s: float = 30) -> int | None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@pytest.fixture(scope="session")
def vcan0() -> str:
    """vcan0, or a skip (a failure when AMT_HIL_REQUIRE_VCAN=1, as in CI's VM) saying why and how to get it."""
    problem = vcan_problem(CHANNEL)
    if problem is not None:
        if vcan_required():
            pytest.fail(f"AMT_HIL_REQUIRE_VCAN=1 but {problem}", pytrace=False)
        pytest.skip(problem)
    return CHANNEL


@pytest.fixture(scope="session")
def vcan_run(vcan0: str, tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> VcanRun:
    """Run ECU + plant on vcan0 with candump recording and the bad frames injected mid-run."""
    folder = tmp_path_factory.mktemp("vcan-run")
    scenario = tomllib.loads((SCENARIOS / f"{SCENARIO}.toml").read_text())
    n_steps = round(scenario["duration_s"] / BASE_CYCLE_S)
    capture = folder / "candump.log"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.monotonic()
    with open(capture, "wb") as cap, open(folder / "candump.err", "wb") as cap_err:
        # -r: a large receive buffer (candump is one of four processes on two vCPUs); -d: report drops
        candump = subprocess.Popen(["candump", "-L", "-d", "-r", "8388608", vcan0], stdout=cap, stderr=cap_err)
    time.sleep(0.3)
    reference = subprocess.Popen(
        [sys.executable, "-m", "tests.vcan.vcan_reference", str(folder / "virtual"), SCENARIO],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    ecu = subprocess.Popen(
        [
            _bin("ecu"),
            "run",
            "--bus",
            vcan0,
            "--mode",
            "lockstep",
            "--log",
            str(folder / "ecu.log"),
            "--timeout",
            str(NODE_TIMEOUT_S),
        ],
        cwd=folder,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    plant = subprocess.Popen(
        [
            _bin("plant-emulator"),
            "run",
            "--bus",
            vcan0,
            "--mode",
            "lockstep",
            "--scenario",
            SCENARIO,
            "--report",
            str(folder / "report"),
            "--log",
            str(folder / "plant.log"),
            "--timeout",
            str(NODE_TIMEOUT_S),
        ],
        cwd=folder,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    injected: list[str] = []
    injected_while_running = False
    try:
        while plant.poll() is None and time.monotonic() - t0 < RUN_LIMIT_S:
            if not injected and _lines(capture) >= INJECT_AFTER_LINES:
                for arg, _ in bad_frames():
                    subprocess.run(["cansend", vcan0, arg], check=True, timeout=30)
                    injected.append(arg)
                injected_while_running = plant.poll() is None
            time.sleep(0.5)
        plant_rc = _stop(plant, signal.SIGTERM) if plant.poll() is None else plant.returncode
        plant_out = plant.communicate()[0]
        ecu_rc = _stop(ecu, signal.SIGTERM)  # lockstep ECU serves steps until stopped: SIGTERM ends it cleanly
        ecu_out = ecu.communicate()[0]
        left = max(10.0, RUN_LIMIT_S - (time.monotonic() - t0))
        try:
            reference_out = reference.communicate(timeout=left)[0]
        except subprocess.TimeoutExpired:
            reference.kill()
            reference_out = reference.communicate()[0] + "\n(killed: over the time limit)"
        time.sleep(0.5)  # candump: let the last frames reach the file
        _stop(candump, signal.SIGTERM)
    finally:
        for proc in (plant, ecu, reference, candump):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    run = VcanRun(
        folder=folder,
        n_steps=n_steps,
        capture=capture,
        ecu_out=ecu_out,
        plant_out=plant_out,
        ecu_rc=ecu_rc,
        plant_rc=plant_rc,
        reference_rc=reference.returncode,
        reference_out=reference_out,
        injected=injected,
        injected_while_running=injected_while_running,
        wall_s=time.monotonic() - t0,
    )
    (folder / "ecu.out").write_text(ecu_out)
    (folder / "plant.out").write_text(plant_out)
    request.config.stash[CAPTURE_STASH] = run.stats
    run.stats["wall_s"] = run.wall_s
    return run


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    """Print what the capture held (CI shows the real-vcan tests ran and how many frames they checked)."""
    stats = config.stash.get(CAPTURE_STASH, None)
    if not stats:
        return
    tr = terminalreporter
    tr.section("real SocketCAN (vcan0) run")
    if "captured" in stats:
        tr.write_line(
            f"candump -L vcan0 captured {stats['captured']} frames; {stats.get('decoded', 0)} decoded "
            f"with cantools against dbc/amt.dbc with counter and CRC verified "
            f"({stats.get('injected', 0)} injected bad frames excluded, "
            f"{stats.get('resends', 0)} lockstep resends)"
        )
    if "per_message" in stats:
        tr.write_line("frames per message: " + ", ".join(f"{k} {v}" for k, v in stats["per_message"].items()))
    if "phases" in stats:
        tr.write_line(f"ECU_Status phase sequence: {stats['phases']}")
    if "kpis" in stats:
        tr.write_line(f"KPIs (vcan == virtual bus): {stats['kpis']}")
    tr.write_line(f"ECU + plant + candump + virtual reference wall time: {stats['wall_s']:.0f} s")
