"""A capture report agrees with the live run: one short lockstep drive of the real ECU and plant on the
virtual bus (the launch: pedal at 0.5 s, lock-up at about 2.11 s), its candump -L log made into a capture
report and compared with the plant's KPIs from its true states, within what the bus allows:

- the shift request and the gear-in are on 10 ms messages, sent at steps k = 0 mod 10: the bus sees them
  up to 10 ms late, never early;
- lock-up: the plant's LOCKUP lies between two 1 ms samples; the bus sees the slip inside one resolution
  step from the first sample after it, or the next when the last slipping step was itself smaller than a
  resolution step: at most 2 ms late; and early by as long as the last slip takes to fall through one
  resolution step (the bus reads a slip below one step as none): 0.125 rpm / |domega_sl/dt| at lock-up, 0.9 ms
  for the launch's 14 rad/s^2;
- min ω_e: the same 1 ms samples through the DBC, half a resolution step (0.0625 rpm) each;
- the capture has no defect: every cyclic message at its period, no CRC failure, no counter gap.
"""

from __future__ import annotations

import json
import math

import pytest

from amt_hil.report.capture_report import QUALITY_NAME, make_capture_report
from ecu import Ecu
from hilbus.bus.codec import DEFAULT_DBC
from hilbus.bus.interface import open_bus
from hilbus.cli.common import open_log
from hilbus.contract.mapping import RPM_PER_RAD_S
from plant_emulator import Plant
from plant_emulator.node import shift_kpis
from tests.nodes.pairs import run_lockstep_pair

N = 2250  #: steps: the launch locks at about 2.11 s, the bus needs 50 ms of hold after it
SLOW_MSG_S = 0.010
LOCK_LAG_S = 0.002
HALF_RPM_STEP = 0.0625 / RPM_PER_RAD_S


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    folder = tmp_path_factory.mktemp("capture-live")
    plant = Plant.create(clutch="new", scenario="default")
    pb, eb = open_bus("virtual:capture-live"), open_bus("virtual:capture-live")
    try:
        with open_log(str(folder / "bus.log"), "lockstep") as log:
            pr, _, pn, _ = run_lockstep_pair(plant, Ecu.create(), pb, eb, N, log=log)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == N, pr.reason
    live = {k.name: k for k in shift_kpis(pn.app)}
    result = make_capture_report(folder / "bus.log", folder / "report", DEFAULT_DBC)
    bus = {r["name"]: r for r in json.loads((folder / "report" / "kpi.json").read_text())["shifts"]}
    return live, bus, folder / "report", result


def test_the_launch_agrees_with_the_live_run_within_the_bus_resolution(drive):
    live, bus, _, _ = drive
    t, b = live["N-1"], bus["N-1"]
    assert t.complete and b["status"] == "complete"
    assert 0 <= b["t_request"] - t.t_request < SLOW_MSG_S + 1e-9
    early = 2.0 * HALF_RPM_STEP / t.slip_accel_lockup  # s: a slip below one resolution step reads as none
    assert -early - 1e-9 <= b["t_lockup"] - t.t_lockup <= LOCK_LAG_S + 1e-9
    assert abs(b["dt_gear_in"] - t.dt_gear_in) <= SLOW_MSG_S + LOCK_LAG_S + early + 1e-9
    assert abs(b["omega_e_min"] - t.omega_e_min) <= HALF_RPM_STEP + 1e-9
    assert b["jerk_peak"] is None  # not on the bus


def test_a_clean_lockstep_capture_has_no_defect(drive):
    *_, report, _ = drive
    import csv

    with open(report / QUALITY_NAME, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        assert r["crc"] == r["length"] == r["counter_lost"] == r["repeats"] == r["jumps"] == "0", r["name"]
        assert r["missing_cycles"] == "0", r["name"]
        if math.isfinite(float(r["period_s"])):
            assert float(r["jitter_max_s"]) <= 1e-6, r["name"]  # stamps k ms exactly, to the µs
    speeds = next(r for r in rows if r["name"] == "PLANT_Speeds")
    assert int(speeds["frames"]) == N


def test_the_capture_report_has_the_launch_figure(drive):
    *_, result = drive
    assert [name for name, _ in result.figures] == ["N-1"]
    assert result.figures[0][1].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_the_runs_key_the_capture_decodes_with_its_macs_unverified(drive, monkeypatch, tmp_path):
    # a capture from a run whose key is gone (amt-hil makes a new one per run): the same KPIs, and the report
    # says which messages' MACs it could not check; with the key (the fixture's run), nothing is unverified
    from hilbus.bus.secoc import KEY_ENV

    live, bus, report, _ = drive
    assert "not verified" not in (report / "report.md").read_text()
    monkeypatch.delenv(KEY_ENV)
    make_capture_report(report.parent / "bus.log", tmp_path / "nokey", DEFAULT_DBC)
    text = (tmp_path / "nokey" / "report.md").read_text()
    assert "the MACs of ECU_Actuation, ECU_GearboxCmd were not verified" in text
    again = {r["name"]: r for r in json.loads((tmp_path / "nokey" / "kpi.json").read_text())["shifts"]}
    assert again == bus
