"""Issue 11: write errors during a run (a full disk: a file that is a symlink to /dev/full; the run folder
removed mid-run; stdout closed under the run) end it cleanly: the summary printed, what was written so far
closed and complete, a non-zero exit and one line naming the file, never a traceback.

The plant's command line runs in-process (``main(argv)``) in lockstep on the virtual bus, with a stand-in
ECU in a thread on the same channel; the closed stdout needs a process of its own."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from hilbus.bus.interface import open_bus
from plant_emulator.cli import main
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.nodetools import popen, read_candump
from tests.nodes.pairs import cli_beside, ecu_node, plant_node

FULL = Path("/dev/full")
pytestmark = pytest.mark.skipif(not FULL.exists(), reason="needs /dev/full")


class HookEcu(FakeEcu):
    """The stand-in ECU, calling ``hook`` once at its ``at``-th step (to pull the run folder away mid-run)."""

    def __init__(self, at: int = 0, hook: Callable[[], None] | None = None) -> None:
        super().__init__()
        self.at, self.hook = at, hook

    def step(self, m, ages=None, e2e_error=False, elapsed=1):  # type: ignore[override]
        if self.hook is not None and self.steps == self.at:
            self.hook()
        return super().step(m, ages, e2e_error, elapsed) if ages is not None else super().step(m)


def _plant_run(tag: str, argv: list[str], ecu: FakeEcu | None = None) -> tuple[int, str, str]:
    """``plant-emulator run --bus virtual:TAG --mode lockstep ARGV`` with a stand-in ECU: (exit, stdout, stderr)."""
    channel = f"virtual:wr-{tag}"
    bus = open_bus(channel)
    try:
        argv = ["run", "--bus", channel, "--mode", "lockstep", "--duration", "0.4", *argv]
        return cli_beside(channel, ecu_node(bus, ecu or FakeEcu()), False, main, argv)
    finally:
        bus.shutdown()


def _quiet(line: str) -> None:
    pass


def _clean_failure(code: int, out: str, err: str, *needles: str) -> None:
    """Exit non-zero, the summary on stdout, the last stderr line naming the file, no traceback."""
    assert code != 0 and "Traceback" not in out + err, (code, err)
    assert "bus traffic of node PLANT" in out  # the summary was printed
    last = err.strip().splitlines()[-1]
    assert all(n in last for n in needles), last


def _complete_csv(path: Path) -> int:
    """Rows of a CSV that ends on a complete record (every row with the header's cells)."""
    text = path.read_text()
    rows = text.splitlines()
    assert text.endswith("\n") and len({len(r.split(",")) for r in rows}) == 1
    return len(rows) - 1


def test_a_full_disk_under_the_bus_log(tmp_path):
    log = tmp_path / "bus.log"
    log.symlink_to(FULL)
    report = tmp_path / "run"
    code, out, err = _plant_run("log", ["--log", str(log), "--report", str(report)])
    _clean_failure(code, out, err, str(log), "No space left on device")
    assert _complete_csv(report / "truth.csv") >= 1  # the other files of the run are closed and complete
    assert (report / "run.json").exists() and (report / "kpi.json").exists()


def test_a_full_disk_under_truth_csv(tmp_path):
    report = tmp_path / "run"
    report.mkdir()
    (report / "truth.csv").symlink_to(FULL)
    log = tmp_path / "bus.log"
    code, out, err = _plant_run("truth", ["--log", str(log), "--report", str(report)])
    _clean_failure(code, out, err, str(report / "truth.csv"), "No space left on device")
    frames = read_candump(log)  # every line parses: the log is closed on a complete record
    assert frames and log.read_text().endswith("\n")
    assert (report / "run.json").exists()  # the report is still written, only truth.csv is lost


def test_the_run_folder_removed_mid_run(tmp_path):
    report = tmp_path / "run"
    log = tmp_path / "bus.log"
    ecu = HookEcu(at=100, hook=lambda: shutil.rmtree(report))
    code, out, err = _plant_run("rmdir", ["--log", str(log), "--report", str(report)], ecu)
    _clean_failure(code, out, err, str(report), "No such file or directory")
    assert ecu.steps > 300  # the run went on to its end (the folder's files were open)
    assert "per-shift KPIs" in out  # the KPI table is printed though it could not be written
    assert read_candump(log) and log.read_text().endswith("\n")


def test_stdout_closed_under_a_run(tmp_path):
    """The plant alone prints its waiting lines into a pipe nobody reads any more."""
    log = tmp_path / "alone.log"
    proc = popen(
        "plant_emulator.cli", "run", "--bus", "virtual", "--mode", "realtime", "--timeout", "3", "--log", str(log)
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    try:
        err = proc.stderr.read()
        code = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert code != 0 and "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1].startswith("plant-emulator: stdout was closed"), err
    assert read_candump(log) and log.read_text().endswith("\n")


def test_closed_loop_with_a_full_disk_under_truth_csv(tmp_path, capsys):
    """The in-process runner streams truth.csv too: the drive runs out, the table is printed, one line, exit 2."""
    from amt_hil.closed_loop import main as closed_loop

    out = tmp_path / "run"
    out.mkdir()
    (out / "truth.csv").symlink_to(FULL)
    code = closed_loop(["--scenario", "launch_1_2", "--duration", "0.5", "--out", str(out), "--no-report"])
    captured = capsys.readouterr()
    assert code == 2 and "Traceback" not in captured.err, captured.err
    assert "E_d paper" in captured.out  # the KPI table
    last = captured.err.strip().splitlines()[-1]
    assert str(out / "truth.csv") in last and "No space left on device" in last, last
    assert _complete_csv(out / "ecu.csv") == 500  # the other stream is complete: one row per cycle


@pytest.mark.parametrize("target", ["bus log", "ecu.csv"])
def test_the_ecu_with_a_full_disk_under_its_files(tmp_path, target):
    """``ecu run --log FILE`` on /dev/full, or ``--report DIR`` with DIR/ecu.csv on it (the ECU's record is
    guarded like the plant's truth.csv), beside a stand-in plant (the lockstep master, in a thread): the run
    stops at the refused write, one line naming the file, exit 2, the summary printed."""
    from ecu.cli import main as ecu_main

    full = tmp_path / "ecu.log" if target == "bus log" else tmp_path / "run" / "ecu.csv"
    full.parent.mkdir(exist_ok=True)
    full.symlink_to(FULL)
    channel = f"virtual:wr-ecu-{target.replace(' ', '-')}"
    bus = open_bus(channel)
    node = plant_node(bus, FakePlant(), 2000)
    option = ["--log", str(full)] if target == "bus log" else ["--report", str(full.parent)]
    try:
        argv = ["run", "--bus", channel, "--mode", "lockstep", "--timeout", "5", *option]
        code, out, err = cli_beside(channel, node, True, ecu_main, argv)
    finally:
        bus.shutdown()
    assert code == 2 and "Traceback" not in out + err, err
    assert "bus traffic of node ECU" in out
    last = err.strip().splitlines()[-1]
    assert str(full) in last and "No space left on device" in last, last
    assert node.app.steps < 2000  # the ECU stopped at its refused write, not at the end of the plant's run
