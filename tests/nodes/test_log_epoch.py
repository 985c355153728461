"""Lockstep bus logs are stamped from a fixed, documented epoch (2000-01-01T00:00:00Z) plus k ms at step k,
so log tools date them correctly and the logs stay the same run to run: checked on a short lockstep run
of the stand-in plant and ECU, read back and converted with python-can's own readers and writers (.asc,
.blf), and against can-utils ``log2asc``'s rule (a frame with ``tv_sec == 0`` is taken for "no start
yet"; can-utils is not installed here, so the property is tested on the candump -L text)."""

from __future__ import annotations

import datetime as dt
import re
from decimal import Decimal

import can
import pytest

from hilbus.bus.interface import open_bus
from hilbus.bus.log import BusLog
from hilbus.cli.noderun import log_time_base
from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S, LOCKSTEP_EPOCH_UTC
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import run_lockstep_pair

N = 200  #: steps (0.2 s simulated)
STEP = Decimal("0.001")
EPOCH_2000 = dt.datetime(2000, 1, 1, tzinfo=dt.UTC)


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("epoch") / "bus.log"
    pb, eb = open_bus("virtual:epoch"), open_bus("virtual:epoch")
    try:
        with BusLog(path) as log:
            pr, er, _, _ = run_lockstep_pair(FakePlant(), FakeEcu(), pb, eb, N, log=log)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == N
    return path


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
