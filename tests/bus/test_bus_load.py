"""Bus load of the contract: frame lengths from the CAN standard, worst case within 50 % at 1 Mbit/s."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from hilbus.bus.load import bus_load, frame_bits_nominal, frame_bits_worst

TOOL = Path(__file__).resolve().parents[2] / "tools" / "busload.py"


def test_frame_lengths_match_the_literature():
    # 8-byte 11-bit-id frame: 111 bits unstuffed incl. 3-bit IFS, 135 bits worst-case stuffed (Davis et al.)
    assert frame_bits_nominal(8) == 111 and frame_bits_worst(8) == 135
    assert frame_bits_nominal(0) == 47 and frame_bits_worst(0) == 47 + 8  # 34+13 + floor(33/4)
    assert frame_bits_nominal(8, extended=True) == 131 and frame_bits_worst(8, extended=True) == 160


def test_worst_case_cyclic_load_within_50_percent():
    load = bus_load()
    assert load.bitrate == 1_000_000
    assert load.cyclic_worst <= load.cyclic_all_135 <= 0.50  # the rule: every frame at 135 bits
    assert load.cyclic_all_135 == pytest.approx(sum(135 / m.cycle_s for m in load.cyclic) / 1e6)
    # recomputed here from the DBC rows, independent of the module's sum
    per_s = sum(m.worst_bits / m.cycle_s for m in load.cyclic)
    assert per_s / load.bitrate == pytest.approx(load.cyclic_worst)
    assert {m.name for m in load.event} == {"HIL_Step", "HIL_StepAck"}
    assert all(m.cycle_s is None for m in load.event)


def test_same_traffic_would_not_fit_at_500_kbit():
    assert bus_load(bitrate=500_000).cyclic_all_135 > 0.50


def test_tool_prints_and_exits_by_the_limit():
    ok = subprocess.run([sys.executable, str(TOOL)], capture_output=True, text=True, timeout=60, check=False)
    assert ok.returncode == 0, ok.stderr
    assert "PLANT_Speeds" in ok.stdout and "HIL_Step" in ok.stdout and "OK" in ok.stdout
    over = subprocess.run(
        [sys.executable, str(TOOL), "--bitrate", "500000"], capture_output=True, text=True, timeout=60, check=False
    )
    assert over.returncode == 1 and "OVER LIMIT" in over.stdout
    bad = subprocess.run(
        [sys.executable, str(TOOL), "--dbc", "/nonexistent.dbc"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
