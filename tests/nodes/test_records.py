"""Issue 12, item 3: the ECU's internal signals leave its process during a bus run (``ecu run --report DIR``:
ecu.csv, which amt-report reads as it reads an in-process run's), and the truth and the ECU's signals are
written as MF4 (``--mf4``) with a unit and a comment per channel, on the bus log's time base.

One lockstep pair over the host-local udp bus (udp_multicast, hop_limit=0): ``ecu run`` (its command line,
in this thread) beside the real plant as the master in a thread, logging the bus; 0.7 s of the
launch_1_2 drive (the pedal is pressed at 0.5 s, so the ECU leaves standby and its references move)."""

from __future__ import annotations

import csv
import datetime as dt
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from ecu import Ecu
from ecu.cli import main as ecu_main
from ecu.signal_columns import ECU_COLUMNS
from hilbus.bus.interface import free_udp_port, open_bus
from hilbus.cli.common import open_log
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S
from hilbus.runtime.recorder import HEAD_COLUMNS
from plant_emulator import Plant
from plant_emulator.node import write_report
from plant_emulator.truth_columns import TRUTH_COLUMNS
from tests.nodes.fakes import FakePlant
from tests.nodes.nodetools import read_candump
from tests.nodes.pairs import cli_beside, plant_node

asammdf = pytest.importorskip("asammdf", reason="MF4 records need the mf4 extra (asammdf)")

N_STEPS = 700
EPOCH = dt.datetime(2000, 1, 1, tzinfo=dt.UTC)  #: the documented lockstep epoch (README, runinfo)
#: the SI units (and "" for counts, flags, enums, strings) a record may declare: anything else is a typo or
#: an engineering unit, which stays at the DBC boundary
SI_UNITS = {"", "s", "m", "m/s", "m/s^2", "rad", "rad/s", "rad/s^2", "N", "N*m", "Pa", "A", "J", "m^3/s", "kg*m^2"}


@pytest.fixture(scope="module")
def bus_run(tmp_path_factory) -> tuple[Path, int]:
    folder = tmp_path_factory.mktemp("records")
    spec = f"udp:{free_udp_port()}"
    bus = open_bus(spec)
    log = open_log(str(folder / "bus.log"), "lockstep")
    plant = Plant.create(scenario="launch_1_2")
    node = plant_node(bus, plant, N_STEPS, csv_path=folder / "truth.csv", log=log, mf4=folder / "truth.mf4")
    argv = ["run", "--bus", spec, "--mode", "lockstep", "--timeout", "2", "--report", str(folder), "--mf4"]
    try:
        code, out, err = cli_beside(spec, node, True, ecu_main, argv)
    finally:
        node.recorder.close()
        log.close()
        bus.shutdown()
    write_report(node.app, folder)  # kpi.csv/kpi.json/events.csv, as plant-emulator run --report writes them
    assert code == 0 and "Traceback" not in err, err
    assert node.app.steps == N_STEPS
    return folder, code


def _csv(path: Path) -> dict[str, list[str]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {name: [r[i] for r in rows[1:]] for i, name in enumerate(rows[0])}


def test_every_recorded_column_is_declared_once_with_an_si_unit():
    plant, ecu = FakePlant(), Ecu.create()
    ecu.step(plant.measurements())
    assert set(Ecu.create().signals()) == set()  # before a cycle there is nothing to record
    assert list(ecu.signals()) == list(ECU_COLUMNS)  # the columns ecu.csv gets, in order
    assert list(Plant.create(scenario="launch_1_2").truth()) == list(TRUTH_COLUMNS)
    for table in (HEAD_COLUMNS, ECU_COLUMNS, TRUTH_COLUMNS):
        assert all(c.unit in SI_UNITS and c.comment for c in table.values()), table


def test_ecu_run_writes_ecu_csv_that_amt_report_reads(bus_run):
    from amt_hil.report.cli import main as report_main
    from amt_hil.report.rundir import load_run

    folder, _ = bus_run
    ecu = _csv(folder / "ecu.csv")
    assert list(ecu)[:2] == ["step", "t_s"] and list(ecu)[2:] == list(ECU_COLUMNS)
    steps = [int(k) for k in ecu["step"]]
    assert steps == list(range(steps[0], N_STEPS)) and steps[0] < 20  # every step the plant ran, from the start
    assert [Decimal(t) for t in ecu["t_s"]] == [Decimal(k) / 1000 for k in steps]  # t_s = k ms, as truth.csv
    assert any(float(w) > 0 for w in ecu["omega_e_ref"])  # the launch began: its references are in the record
    run = load_run(folder)
    assert run.ecu_source.startswith("ecu.csv") and not run.missing  # the references are there to plot
    assert {"omega_e_ref", "omega_c_ref", "x_c_ref", "T_c_hat"} <= set(run.ecu)
    assert report_main([str(folder)]) == 0
    assert "ecu.csv" in (folder / "report.md").read_text()


def _mf4(path: Path):
    mdf = asammdf.MDF(str(path))
    return mdf, {ch.name: ch for group in mdf.groups for ch in group.channels}


def test_the_truth_mf4_has_units_and_the_bus_logs_time_base(bus_run):
    mdf = _check_mf4(bus_run[0], "truth.mf4", "truth.csv", TRUTH_COLUMNS)
    assert set(mdf.get("mode").samples) <= {b"engaged", b"slipping", b"neutral-sync"}  # a string channel
    assert mdf.get("gear").samples.dtype.kind == "i"


def test_the_ecu_mf4_has_units_and_the_bus_logs_time_base(bus_run):
    folder, _ = bus_run
    mdf = _check_mf4(folder, "ecu.mf4", "ecu.csv", ECU_COLUMNS)
    phase = mdf.get("phase")
    assert phase.samples.dtype.kind == "i" and phase.unit == ""  # an enum stays an integer channel
    # the ECU's commands of step k are on the bus at epoch + k ms: the record's axis is that of the log
    frames = read_candump(folder / "bus.log")
    actuation = sorted({round((ts - LOCKSTEP_EPOCH_S) / BASE_PERIOD_S) for ts, ident, _, _ in frames if ident == 0x110})
    assert [round(t / BASE_PERIOD_S) for t in mdf.get("omega_e_ref").timestamps] == actuation


def _check_mf4(folder: Path, mf4: str, record: str, columns: dict) -> asammdf.MDF:
    """The MF4 parses; its channels are the CSV's columns with the declared units and comments; its header
    starts at the lockstep epoch, as the bus log's first frame; its axis is t_s within one cycle."""
    mdf, channels = _mf4(folder / mf4)
    rows = _csv(folder / record)
    assert set(rows) <= set(channels)
    for name in rows:
        want = {**HEAD_COLUMNS, **columns}[name]
        assert (channels[name].unit, channels[name].comment) == (want.unit, want.comment), name
    assert mdf.header.start_time.astimezone(dt.UTC) == EPOCH
    first_frame = read_candump(folder / "bus.log")[0][0]
    assert dt.datetime.fromtimestamp(first_frame, dt.UTC) == EPOCH  # step 0's frames: the log starts there too
    axis = mdf.get("t_s").timestamps
    t_s = np.array([float(t) for t in rows["t_s"]])
    assert len(axis) == len(t_s) and np.all(np.abs(axis - t_s) < BASE_PERIOD_S)
    assert axis[0] == pytest.approx(int(rows["step"][0]) * BASE_PERIOD_S, abs=1e-9)
    for name in ("t_s", *[c for c, k in columns.items() if k.unit and c in rows][:5]):
        values = np.array([float(v) for v in rows[name]])
        np.testing.assert_allclose(mdf.get(name).samples, values, rtol=0, atol=0)  # the CSV's digits exactly
    return mdf


def test_mf4_without_report_is_one_line_exit_2(capsys):
    assert ecu_main(["run", "--bus", "virtual:none", "--mf4"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--report" in err and "\n" not in err


def test_ctrl_c_leaves_a_complete_ecu_csv_and_its_mf4(tmp_path):
    """``ecu run --report DIR --mf4`` stopped by SIGINT mid-run (beside a stand-in plant, udp lockstep):
    ecu.csv ends on a complete row and its MF4 copy holds the same rows."""
    import signal
    import threading
    import time

    from hilbus.runtime.lockstep import LockstepOptions, run_master
    from tests.nodes.nodetools import popen

    spec = f"udp:{free_udp_port()}"
    bus = open_bus(spec)
    node = plant_node(bus, FakePlant(), 10**6)
    stop = threading.Event()
    options = LockstepOptions(timeout_s=5.0)
    th = threading.Thread(target=run_master, args=(node.app, node.endpoint, node.receiver, options, stop, print))
    ecu = popen("ecu.cli", "run", "--bus", spec, "--mode", "lockstep", "--report", str(tmp_path), "--mf4")
    record = tmp_path / "ecu.csv"
    try:
        th.start()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not record.exists() or record.stat().st_size < 20_000):
            time.sleep(0.05)
        ecu.send_signal(signal.SIGINT)
        out, err = ecu.communicate(timeout=30)
    finally:
        stop.set()
        th.join(timeout=10)
        bus.shutdown()
        if ecu.poll() is None:
            ecu.kill()
    assert ecu.returncode == 0 and "Traceback" not in out + err, err
    text = record.read_text()
    rows = list(csv.reader(text.splitlines()))
    assert text.endswith("\n") and len(rows) > 10 and {len(r) for r in rows} == {len(rows[0])}
    mdf, channels = _mf4(tmp_path / "ecu.mf4")
    assert len(mdf.get("step").samples) == len(rows) - 1 and set(rows[0]) <= set(channels)


def test_closed_loop_mf4_without_out_is_one_line_exit_2(capsys):
    from amt_hil.closed_loop import main as closed_loop

    assert closed_loop(["--scenario", "launch_1_2", "--mf4"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--out" in err and "\n" not in err


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_an_mf4_on_a_full_disk_is_one_line_and_the_csv_stays(tmp_path):
    from hilbus.runtime.recorder import StepRecorder

    (tmp_path / "r.mf4").symlink_to("/dev/full")
    rec = StepRecorder(tmp_path / "r.csv", realtime=False, mf4=tmp_path / "r.mf4")
    for k in range(10):
        rec.record(k, k * 1e-3, {"x": float(k)})
    rec.close()
    assert rec.error is not None and "\n" not in rec.error
    assert str(tmp_path / "r.mf4") in rec.error and "No space left on device" in rec.error
    assert len((tmp_path / "r.csv").read_text().splitlines()) == 11  # header and the 10 rows
