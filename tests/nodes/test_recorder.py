"""The plant node's truth recorder streams: with a file it keeps no rows (memory does not grow with the run
beyond the KPI signals), flushes at a bounded interval, writes the same bytes as a recorder that keeps its
rows, and reads them back to the digits written: floats to 12 significant digits, t_s as the decimal
k/1000 of its step, the realtime bus time to the µs."""

from __future__ import annotations

import csv
import tracemalloc
from decimal import Decimal
from pathlib import Path

import pytest

from plant_emulator.node import FLUSH_EVERY, TruthRecorder, truth_round_trip


def _truth(k: int) -> dict:
    """A truth row shaped like the plant's: ~60 fields, floats, ints, bools, a string."""
    t = k * 1e-3
    row = {
        "t": t,
        "omega_e": 100.0 + t / 3.0,
        "T_c": 40.0 * t,
        "dissipated": 7.0 * t,
        "vehicle_accel": 0.1,
        "gear": 1 + k // 1000,
        "pedal": 0.3,
        "omega_w": t / 7.0,
        "locked": k % 2 == 0,
        "mode": "slipping",
    }
    row.update({f"x{i}": t * (i + 0.5) / 3.0 for i in range(50)})
    return row


def _peak_bytes(path: Path, n: int) -> int:
    rec = TruthRecorder(path, realtime=True)
    tracemalloc.start()
    try:
        for k in range(n):
            rec.record(k, k * 1e-3, _truth(k), bus_time_s=1e9 + k * 1e-3)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        rec.close()


def test_memory_does_not_grow_with_the_run(tmp_path):
    short, long = _peak_bytes(tmp_path / "a.csv", 2000), _peak_bytes(tmp_path / "b.csv", 6000)
    per_row = (long - short) / 4000
    row_size = len((tmp_path / "b.csv").read_bytes()) / 6000
    # a kept row would cost its CSV size and more (a dict of Python objects); a streamed one nothing
    assert per_row < 0.01 * row_size, f"{per_row:.0f} B per row (a CSV row is {row_size:.0f} B)"


def test_streamed_file_equals_the_kept_rows_file_and_reads_back_exactly(tmp_path):
    streamed = TruthRecorder(tmp_path / "s.csv", realtime=False)
    kept = TruthRecorder(tmp_path / "k.csv", realtime=False, keep_rows=True)
    for k in range(300):
        streamed.record(k, k * 1e-3, _truth(k))
        kept.record(k, k * 1e-3, _truth(k))
    back = streamed.rows  # read from the file while it is still open
    streamed.close(), kept.close()
    assert (tmp_path / "s.csv").read_bytes() == (tmp_path / "k.csv").read_bytes()
    assert back == [{k: truth_round_trip(v) for k, v in row.items()} for row in kept.rows] and back[8]["locked"]
    assert abs(back[7]["omega_e"] - _truth(7)["omega_e"]) <= 5e-12 * _truth(7)["omega_e"]  # half a 12th digit
    assert TruthRecorder(None, realtime=False).rows == []  # without a file the rows are kept (tests)


def test_csv_is_flushed_at_a_bounded_interval(tmp_path):
    path = tmp_path / "t.csv"
    rec = TruthRecorder(path, realtime=False)
    for k in range(FLUSH_EVERY + FLUSH_EVERY // 2):
        rec.record(k, k * 1e-3, _truth(k))
    with open(path, newline="") as f:
        on_disk = list(csv.reader(f))
    rec.close()
    assert FLUSH_EVERY <= len(on_disk) - 1 <= FLUSH_EVERY + FLUSH_EVERY // 2  # a hard kill now loses < 100


def _wall(k: int) -> float:
    return 1.7e9 + k * 1.0000003e-3  # a wall clock near 2024, off the ms grid


def test_times_are_written_without_float_noise(tmp_path):
    """t_s = k ms is written as the decimal k/1000, a float summed over steps (2.113999999999878, the
    issue's example) at 12 significant digits, the realtime bus time (~1e9 s) to the µs."""
    path = tmp_path / "t.csv"
    rec = TruthRecorder(path, realtime=True)
    steps = [0, 1, 7, 2114, 45_000, 99_999]
    for k in steps:
        rec.record(k, k * 1e-3, {"t": 2.113999999999878, "omega_e": 1.0 / 3.0}, bus_time_s=_wall(k))
    rec.close()
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [Decimal(r["t_s"]) for r in rows] == [Decimal(k) / 1000 for k in steps]
    assert {r["t"] for r in rows} == {"2.114"} and rows[0]["omega_e"] == "0.333333333333"
    assert [r["bus_time_s"] for r in rows] == [str(Decimal(_wall(k)).quantize(Decimal("0.000001"))) for k in steps]


def _summed(k: int) -> float:
    """The plant's clock after k steps of 1 ms: a float sum, as Plant.step keeps it (4.500999999999838)."""
    t = 0.0
    for _ in range(k):
        t += 1e-3
    return t


def test_event_and_kpi_times_are_written_as_the_decimal_of_their_step(tmp_path):
    """The issue's float noise: an event at the summed time of step 4501 (plus a 0.1 ms sub-step) is written
    4.501 and 4.5013 in events.csv, and the KPI times in kpi.csv and kpi.json likewise."""
    import json

    from plant_emulator.kpi import ShiftKpi
    from plant_emulator.node import write_events, write_kpi_files

    request, sub = _summed(4501), _summed(4501) + 3e-4
    assert repr(request) != "4.501"  # the noise is there to remove
    write_events(tmp_path, [(request, "SHIFT_REQUEST", ""), (sub, "GEAR_IN", "")])
    with open(tmp_path / "events.csv", newline="") as f:
        assert [r["t_s"] for r in csv.DictReader(f)] == ["4.501", "4.5013"]
    nan = float("nan")
    row = ShiftKpi("1-2", 2, request, sub, _summed(4600), _summed(5399) + 6e-4, 1.0, nan, nan, 0, 0, 0, False, 0, True)
    write_kpi_files(tmp_path, [row], "table")
    with open(tmp_path / "kpi.csv", newline="") as f:
        written = next(csv.DictReader(f))
    shift = json.loads((tmp_path / "kpi.json").read_text())["shifts"][0]
    for doc in (written, shift):
        assert [str(doc[k]) for k in ("t_request", "t_gear_in", "t_torque", "t_lockup")] == [
            "4.501",
            "4.5013",
            "4.6",
            "5.3996",
        ]
        assert str(doc["dt_gear_in"]) == "0.8983"  # t_lockup - t_gear_in, a difference of two noisy sums


def test_an_mf4_copy_of_a_realtime_record_is_on_the_wall_clock(tmp_path):
    """Realtime: the MF4 header starts at the first row's wall time and the axis is bus_time_s from there (the
    base of a realtime bus log's stamps); units and comments from the columns given."""
    asammdf = pytest.importorskip("asammdf", reason="MF4 records need the mf4 extra (asammdf)")
    import datetime as dt

    from hilbus.runtime.recorder import Column, StepRecorder

    mf4 = tmp_path / "r.mf4"
    rec = StepRecorder(tmp_path / "r.csv", realtime=True, columns={"omega_e": Column("rad/s", "engine")}, mf4=mf4)
    for k in range(250):
        rec.record(k, k * 1e-3, {"omega_e": 100.0 + k, "mode": "slipping" if k < 200 else "neutral-sync"}, _wall(k))
    rec.close()
    mdf = asammdf.MDF(str(mf4))
    start = Decimal(_wall(0)).quantize(Decimal("0.000001"))
    assert mdf.header.start_time.astimezone(dt.UTC) == dt.datetime.fromtimestamp(float(start), dt.UTC)
    axis = mdf.get("omega_e").timestamps
    wall = [float(Decimal(_wall(k)).quantize(Decimal("0.000001")) - start) for k in range(250)]
    assert list(axis) == pytest.approx(wall, abs=1e-9)  # the CSV's µs stamps, from the first one
    assert (mdf.get("omega_e").unit, mdf.get("omega_e").comment) == ("rad/s", "engine")
    assert list(mdf.get("mode").samples[[0, 199, 200]]) == [b"slipping", b"slipping", b"neutral-sync"]
    assert mdf.get("step").samples.tolist() == list(range(250))
