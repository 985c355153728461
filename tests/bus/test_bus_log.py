"""BusLog: python-can writers by extension, read back by python-can (and cantools for .log), complete
after Ctrl-C, SIGTERM or SIGHUP in the middle of a run."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import can
import cantools
import pytest

from hilbus.bus.codec import DEFAULT_DBC, Codec, Decoded
from hilbus.bus.log import BusLog, LogError

SUFFIXES = (".log", ".asc", ".blf")


def _frames(n: int) -> list[can.Message]:
    plant, ecu = Codec("PLANT"), Codec("ECU")
    out = []
    t = 1_700_000_000.0
    for k in range(n):
        out.append(plant.encode("PLANT_Speeds", {"EngineSpeed": 800.0 + k}, timestamp=t + k * 1e-3))
        out.append(ecu.encode("ECU_Actuation", {"SolenoidCurrent": 0.001 * k}, timestamp=t + k * 1e-3 + 2e-4))
    return out


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_written_log_reads_back(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    frames = _frames(50)
    with BusLog(path) as log:
        for i, msg in enumerate(frames):
            log.log(msg, rx=bool(i % 2))
    back = list(can.LogReader(str(path)))
    assert len(back) == len(frames) == log.frames
    for a, b in zip(frames, back, strict=True):
        assert (b.arbitration_id, bytes(b.data), b.is_extended_id) == (a.arbitration_id, bytes(a.data), False)
        # .asc stores times relative to the start of the log; all three keep the spacing
        assert b.timestamp - back[0].timestamp == pytest.approx(a.timestamp - frames[0].timestamp, abs=1e-5)


def test_log_is_candump_format_and_cantools_decodes_it(tmp_path):
    path = tmp_path / "run.log"
    with BusLog(path, channel="vcan0") as log:
        for msg in _frames(5):
            log.log(msg)
    first = path.read_text().splitlines()[0]
    assert first.startswith("(1700000000.000000) vcan0 100#")
    db = cantools.database.load_file(str(DEFAULT_DBC))
    with path.open() as f:
        decoded = [db.decode_message(e.frame_id, e.data) for e in cantools.logreader.Parser(f)]
    assert len(decoded) == 10 and decoded[0]["EngineSpeed"] == 800.0


def test_unknown_extension_and_unwritable_path(tmp_path):
    with pytest.raises(LogError, match=r"\.log"):
        BusLog(tmp_path / "run.txt")
    (tmp_path / "file").write_text("")
    with pytest.raises(LogError):
        BusLog(tmp_path / "file" / "run.log")


CHILD = textwrap.dedent("""
    import sys, time
    from hilbus.bus.codec import Codec
    from hilbus.bus.log import BusLog
    from hilbus.cli.common import stop_on_signals
    plant = Codec("PLANT")
    n = 0
    with BusLog(sys.argv[1]) as log, stop_on_signals() as stop:
        while not stop.is_set():
            log.log(plant.encode("PLANT_Speeds", {"EngineSpeed": float(n % 8000)}))
            n += 1
            if n == 200:
                print("ready", flush=True)
            time.sleep(0.0002)
        print("stopped", flush=True)
    print("frames", n, flush=True)
""")


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_log_complete_after_a_stop_signal(tmp_path, suffix, signum):
    """A node stops at a step boundary on SIGINT/SIGTERM/SIGHUP (as the command lines do) and closes its log:
    every frame it logged reads back."""
    path = tmp_path / f"run{suffix}"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.05)
        child.send_signal(signum)
        out, _ = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
    lines = out.split("\n")
    assert "stopped" in lines and child.returncode == 0
    logged = int(next(line for line in lines if line.startswith("frames")).split()[1])
    back = list(can.LogReader(str(path)))
    assert logged >= 200 and len(back) == logged
    decoder = Codec("ECU")
    assert all(isinstance(decoder.decode(m), Decoded) for m in back)
