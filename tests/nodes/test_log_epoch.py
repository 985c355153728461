"""Lockstep bus logs are stamped from a fixed, documented epoch (2000-01-01T00:00:00Z) plus k ms at step k,
so log tools date them correctly and the logs stay the same run to run: checked on a short lockstep run
of the stand-in plant and ECU, read back and converted with python-can's own readers and writers (.asc,
.blf), against can-utils ``log2asc``'s rule (a frame with ``tv_sec == 0`` is taken for "no start yet") on the
candump -L text and, where can-utils is installed (CI installs it), through ``log2asc`` itself, and as an MF4 log
read by asammdf (its time axis from 0 at the epoch, not from the wall clock at opening)."""

from __future__ import annotations

import datetime as dt
import re
import shutil
import subprocess
from decimal import Decimal

import can
import pytest

from hilbus.bus.interface import open_bus
from hilbus.cli.common import UserError, open_log
from hilbus.cli.noderun import log_time_base
from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S, LOCKSTEP_EPOCH_UTC
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import run_lockstep_pair

N = 200  #: steps (0.2 s simulated)
STEP = Decimal("0.001")
EPOCH_2000 = dt.datetime(2000, 1, 1, tzinfo=dt.UTC)


def _lockstep_log(path, channel: str):
    pb, eb = open_bus(f"virtual:{channel}"), open_bus(f"virtual:{channel}")
    try:
        with open_log(str(path), "lockstep") as log:
            pr, er, _, _ = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, N, log=log)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == N
    return path


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    return _lockstep_log(tmp_path_factory.mktemp("epoch") / "bus.log", "epoch")


def _stamps(path) -> list[Decimal]:
    return [Decimal(m.group(1)) for m in re.finditer(r"^\((\d+\.\d{6})\)", path.read_text(), re.M)]


def test_the_epoch_is_the_documented_instant():
    assert dt.datetime.fromtimestamp(LOCKSTEP_EPOCH_S, dt.UTC) == EPOCH_2000
    assert LOCKSTEP_EPOCH_UTC == "2000-01-01T00:00:00Z"
    base = log_time_base("lockstep")
    assert base["epoch_s"] == LOCKSTEP_EPOCH_S and base["step_s"] == 0.001


def test_candump_stamps_start_at_the_epoch_and_step_by_one_ms(log_path):
    stamps = _stamps(log_path)
    assert stamps[0] == Decimal(int(LOCKSTEP_EPOCH_S))  # the first frame: step 0 at the epoch exactly
    # log2asc: every frame's integer seconds non-zero (tv_sec == 0 would read as "no start yet")
    assert all(int(s) > 0 for s in stamps)
    steps = sorted(set(stamps))
    assert [b - a for a, b in zip(steps, steps[1:], strict=False)] == [STEP] * (len(steps) - 1)
    assert steps[-1] - steps[0] == STEP * (N - 1)  # steps 0 .. N-1 are sent; the plant is done after N
    assert stamps == sorted(stamps)  # monotonic


def test_python_can_converters_date_the_log_in_2000(log_path, tmp_path):
    frames = list(can.LogReader(str(log_path)))
    assert dt.datetime.fromtimestamp(frames[0].timestamp, dt.UTC) == EPOCH_2000
    asc, blf = tmp_path / "bus.asc", tmp_path / "bus.blf"
    for path in (asc, blf):
        with can.Logger(str(path)) as out:
            for msg in frames:
                out.on_message_received(msg)
    trigger = next(ln for ln in asc.read_text().splitlines() if ln.startswith("Begin Triggerblock"))
    start = EPOCH_2000.astimezone()  # the .asc writer states the start in local time
    assert trigger.endswith(f"{start:%b %d %H:%M:%S}.0 {start:%Y}"), trigger
    back_asc = list(can.ASCReader(str(asc), relative_timestamp=False))
    back_blf = list(can.LogReader(str(blf)))
    for back in (back_asc, back_blf):
        assert len(back) == len(frames)
        assert back[0].timestamp == pytest.approx(LOCKSTEP_EPOCH_S, abs=1e-3)
        assert back[-1].timestamp - back[0].timestamp == pytest.approx(
            frames[-1].timestamp - frames[0].timestamp, abs=1e-5
        )


def test_an_mf4_log_counts_from_the_epoch(log_path, tmp_path):
    asammdf = pytest.importorskip("asammdf", reason="MF4 logs need the mf4 extra (asammdf)")
    path = _lockstep_log(tmp_path / "bus.mf4", "epoch-mf4")
    mdf = asammdf.MDF(str(path))
    assert mdf.header.start_time.astimezone(dt.UTC) == EPOCH_2000
    axis = mdf.get("CAN_DataFrame").timestamps
    candump = _stamps(log_path)  # the same run's frames as candump -L has them
    assert len(axis) == len(candump)
    # float64 stamps near 9.5e8 s carry 1.2e-7 s of rounding; the axis is relative to the epoch
    assert axis[0] == pytest.approx(0.0, abs=1e-6) and axis[-1] == pytest.approx((N - 1) * 1e-3, abs=1e-6)
    back = list(can.LogReader(str(path)))
    assert dt.datetime.fromtimestamp(round(back[0].timestamp), dt.UTC) == EPOCH_2000


def test_mf4_without_asammdf_is_one_line_naming_the_fix(tmp_path, monkeypatch):
    def missing(*args, **kwargs):
        raise NotImplementedError("The asammdf package was not found.")

    monkeypatch.setattr(can.io, "MF4Writer", missing)
    with pytest.raises(UserError) as err:
        open_log(str(tmp_path / "run.mf4"), "lockstep")
    assert "amt-hil[mf4]" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.skipif(shutil.which("log2asc") is None, reason="can-utils' log2asc is not installed")
def test_can_utils_log2asc_gives_one_date_and_monotonic_times_from_zero(log_path, tmp_path):
    # the real tool (where can-utils is installed): one `date` header at the epoch, the first frame at 0 and
    # every later one k ms after it; at tv_sec == 0 it wrote a date header per frame and shifted them by 1 s
    iface = log_path.read_text().split("\n", 1)[0].split()[1]
    out = tmp_path / "bus.asc"
    subprocess.run(["log2asc", "-I", str(log_path), "-O", str(out), iface], check=True, timeout=30)
    lines = out.read_text().splitlines()
    dates = [ln for ln in lines if ln.startswith("date ")]
    assert dates == ["date Sat Jan  1 00:00:00 2000"]
    times = [Decimal(ln.split()[0]) for ln in lines if re.match(r"^\s+\d+\.\d{6} ", ln)]
    assert len(times) == len(_stamps(log_path))
    assert times[0] == 0 and times == sorted(times)
    assert sorted(set(times)) == [STEP * k for k in range(N)]
