"""The report of a capture alone (``amt-report --capture FILE``).

A hand-made capture, written with the bench's codec in each log format, carries a synthetic launch whose
KPIs follow from its construction (engine at 1000 rpm, clutch speed ramped linearly to it, constant
T̂_c) and defects placed by hand, whose counts are therefore known: a dropped frame, two dropped in a row,
a frame with a broken CRC, a truncated frame, a duplicated frame, a frame 2 ms late and foreign ids.
The capture-quality figures and the KPIs must come out as constructed; the command behaves as one."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from matplotlib.image import imread

from amt_hil.report import cli as report_cli
from amt_hil.report.build import figure_name
from amt_hil.report.capture_kpi import LOCK_HOLD_S, SLOPE_S
from amt_hil.report.capture_read import read_capture
from amt_hil.report.capture_report import slip_resolution
from hilbus.bus.codec import DEFAULT_DBC, Codec
from hilbus.bus.log import BusLog
from hilbus.contract.mapping import RPM_PER_RAD_S
from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S

DT = 1e-3
N = 400  #: steps of the hand-made capture
PRESS_K = 50  #: pedal pressed (a 10 ms PLANT_Driver step)
RAMP = (60, 260)  #: the clutch speed ramps from 0 to the engine's 1000 rpm over these steps
ENGINE_RPM = 1000.0
TC_HAT = 50.0  #: N·m, the ECU's estimate from the first ECU_Status at or after RAMP[0]
# the defects (all after lock-up + hold, so the KPIs are untouched)
DROP_SPEEDS = (340,)  #: one PLANT_Speeds frame missing: counter lost 1, one missing cycle
DROP_SPEEDS_PAIR = (360, 361)  #: two in a row: the counter jumps by 3 > E2EMaxDeltaCounter 2, two missing cycles
BAD_CRC_CLUTCH = 345  #: PLANT_ClutchLoop with a flipped payload bit: CRC failure; the next frame's counter: 1 lost
DUP_STATUS = 350  #: ECU_Status sent twice: one repeat
LATE_DRIVER = 370  #: PLANT_Driver stamped 2 ms late: gaps 12 and 8 ms, jitter 2 ms twice
SHORT_GEARBOX = 380  #: PLANT_Gearbox one byte short: a length failure; the next frame's counter: 1 lost
FOREIGN_ID, FOREIGN_N = 0x7FF, 3


def _clutch_rpm(k: int) -> float:
    a, b = RAMP
    return ENGINE_RPM * min(max((k - a) / (b - a), 0.0), 1.0)


def _frames() -> list[can.Message]:
    plant, ecu = Codec("PLANT"), Codec("ECU")
    out: list[can.Message] = []
    for k in range(N):
        ts = LOCKSTEP_EPOCH_S + k * DT
        speeds = plant.encode("PLANT_Speeds", {"EngineSpeed": ENGINE_RPM, "ClutchSpeed": _clutch_rpm(k)}, ts)
        if k not in DROP_SPEEDS + DROP_SPEEDS_PAIR:
            out.append(speeds)
        loop = plant.encode("PLANT_ClutchLoop", {"BearingPosition": 10.0}, ts)
        if k == BAD_CRC_CLUTCH:
            loop.data[3] ^= 0x10
        out.append(loop)
        out.append(ecu.encode("ECU_Actuation", {}, ts))
        if k % 10:
            continue
        gearbox = plant.encode("PLANT_Gearbox", {"GearEngaged": 1}, ts)
        if k == SHORT_GEARBOX:
            gearbox = can.Message(
                timestamp=ts, arbitration_id=gearbox.arbitration_id, is_extended_id=False, data=gearbox.data[:-1]
            )
        out.append(gearbox)
        pedal = 40.0 if k >= PRESS_K else 0.0
        out.append(plant.encode("PLANT_Driver", {"AccelPedal": pedal}, ts + (0.002 if k == LATE_DRIVER else 0.0)))
        out.append(ecu.encode("ECU_GearboxCmd", {}, ts))
        tc = TC_HAT if k >= RAMP[0] else 0.0
        status = ecu.encode("ECU_Status", {"Phase": 1, "ClutchTorqueEstimate": tc, "KissPointEstimate": 12.0}, ts)
        out += [status, status] if k == DUP_STATUS else [status]
    out += [
        can.Message(timestamp=LOCKSTEP_EPOCH_S + i * DT, arbitration_id=FOREIGN_ID, is_extended_id=False, data=b"\0")
        for i in range(3)
    ]
    return sorted(out, key=lambda m: m.timestamp)


def _write(path) -> None:
    with BusLog(path, start_s=LOCKSTEP_EPOCH_S) as log:
        for msg in _frames():
            log.log(msg)


@pytest.fixture(scope="module", params=[".log", ".asc", ".blf", ".mf4"])
def capture(request, tmp_path_factory):
    if request.param == ".mf4":
        pytest.importorskip("asammdf", reason="MF4 needs the mf4 extra (asammdf)")
    path = tmp_path_factory.mktemp("capture") / f"bus{request.param}"
    _write(path)
    return read_capture(path, DEFAULT_DBC)


def _quality(capture) -> dict:
    return {q.name: q for q in capture.quality.rows()}


def test_the_defects_are_counted_as_constructed(capture):
    q = _quality(capture)
    sp, cl, gb, dr, st = (
        q[n] for n in ("PLANT_Speeds", "PLANT_ClutchLoop", "PLANT_Gearbox", "PLANT_Driver", "ECU_Status")
    )
    assert (sp.frames, sp.counter_lost, sp.jumps, sp.missing_cycles, sp.crc) == (N - 3, 1, 1, 3, 0)
    assert (cl.frames, cl.crc, cl.counter_lost, cl.missing_cycles) == (N, 1, 1, 0)  # the bad frame held its slot
    assert (gb.length, gb.counter_lost, gb.missing_cycles) == (1, 1, 0)
    assert (st.repeats, st.frames, st.missing_cycles) == (1, N // 10 + 1, 0)
    assert dr.jitter_max_s == pytest.approx(0.002, abs=1e-6) and dr.jitter_p50_s == pytest.approx(0.0, abs=1e-6)
    assert sp.jitter_max_s == pytest.approx(0.002, abs=1e-6)  # the 3 ms gap of the pair
    assert dict(capture.quality.unknown_ids) == {FOREIGN_ID: FOREIGN_N}
    clean = [x for n, x in q.items() if n in ("ECU_Actuation", "ECU_GearboxCmd")]
    for x in clean:
        assert (x.crc, x.length, x.counter_lost, x.repeats, x.jumps, x.missing_cycles) == (0,) * 6, x.name
        assert x.jitter_max_s == pytest.approx(0.0, abs=1e-6), x.name


def test_signals_are_rebuilt_on_the_run_time_base(capture):
    s = capture.samples
    # one sample per PLANT_Speeds frame passing the receive rule: 3 dropped, the one after the pair is a jump
    assert len(s["t_s"]) == N - 3 - 1
    assert s["t_s"][:5].tolist() == [k * DT for k in range(5)]  # from the lockstep epoch, to the µs
    assert np.all(s["omega_e"] == ENGINE_RPM / RPM_PER_RAD_S)
    assert s["x_c"][0] == pytest.approx(0.010)
    assert np.all(s["gear"] == 1)


def test_launch_kpis_follow_from_the_construction(capture, tmp_path):
    from amt_hil.report.capture_kpi import capture_kpis

    (row,) = capture_kpis(capture.samples, capture.status, slip_resolution(DEFAULT_DBC))
    assert (row.name, row.status) == ("N-1", "complete")
    assert row.t_request == pytest.approx(PRESS_K * DT, abs=2e-6)
    assert row.t_torque == pytest.approx(RAMP[0] * DT, abs=2e-6)
    assert row.t_lockup == pytest.approx(RAMP[1] * DT, abs=1e-3 + 2e-6)  # within one sample of the ramp's end
    slip0 = ENGINE_RPM / RPM_PER_RAD_S  # rad/s at the ramp's start
    ramp_s = (RAMP[1] - RAMP[0]) * DT
    # E_d: constant slip from the press to the ramp, then the triangle, times the constant T̂_c (T̂_c is 0
    # before RAMP[0], so only the ramp counts); the left-rectangle sum exceeds the integral by at most
    # one sample of slip·T̂_c
    want = 0.5 * slip0 * ramp_s * TC_HAT
    assert abs(row.E_d - want) <= slip0 * TC_HAT * DT + 1e-9
    assert row.slip_accel_lockup == pytest.approx(slip0 / ramp_s, abs=slip_resolution(DEFAULT_DBC) / SLOPE_S)
    assert math.isnan(row.jerk_peak) and math.isnan(row.rollback_m)  # not on the bus


def test_lock_needs_the_hold(capture):
    from amt_hil.report.capture_kpi import lock_runs

    t = np.arange(100) * DT
    slip = np.ones(100)
    slip[10 : 10 + round(LOCK_HOLD_S / DT)] = 0.0  # 50 samples: 49 ms, one short of the hold
    slip[70:] = 0.0  # 30 samples
    assert lock_runs(t, slip, 0.01) == []
    slip[10 : 11 + round(LOCK_HOLD_S / DT)] = 0.0
    assert lock_runs(t, slip, 0.01) == [10]


def test_amt_report_capture_writes_the_report(tmp_path):
    path = tmp_path / "bus.log"
    _write(path)
    assert report_cli.main(["--capture", str(path)]) == 0
    out = tmp_path / "bus-report"
    for name in ("report.md", "kpi.json", "quality.csv", figure_name("N-1")):
        assert (out / name).is_file(), name
    img = imread(out / figure_name("N-1"))
    assert np.mean(np.any(img[..., :3] < 0.9, axis=-1)) > 0.05  # not blank
    md = (out / "report.md").read_text()
    assert "## Capture quality" in md and "`E_d`: estimate" in md
    assert "T_c (true clutch torque): not on the bus" in md
    assert "| PLANT_Speeds | 1.000 | 397 | 0 | 0 | 0 | 1 | 0 | 1 | 3 |" in md


def _exit_code(argv: list[str]) -> int:
    try:
        return report_cli.main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code or 0)


@pytest.mark.parametrize(
    "argv",
    [["--capture", "nowhere.log"], ["--capture", "x.txt"], [], ["somedir", "--capture", "x.log"], ["d", "--out", "o"]],
)
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.txt").write_text("")
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("amt-report: ") and "\n" not in err and "Traceback" not in err


def test_a_capture_of_no_bench_bus_is_refused(tmp_path, capsys):
    path = tmp_path / "other.log"
    path.write_text(f"({LOCKSTEP_EPOCH_S:.6f}) can0 123#00\n")
    assert report_cli.main(["--capture", str(path)]) == 2
    assert "no valid PLANT_Speeds frame" in capsys.readouterr().err
