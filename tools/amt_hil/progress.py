"""The main job's progress while both nodes run: read from the tail of the plant's truth.csv (the plant
streams it, flushed every 0.1 s simulated), so neither node has to report anything."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

TAIL_BYTES = 8192  #: enough for the last complete row of truth.csv (a row is about 1 kB)
EVERY_S = 5.0  #: a progress line every this many seconds of wall time


def last_row(path: Path) -> dict[str, str] | None:
    """The header and the last complete row of a CSV file being written, or None before the first row."""
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().rstrip("\n").split(",")
            f.seek(0, 2)
            size = f.tell()
            f.seek(max(0, size - TAIL_BYTES))
            lines = f.read().decode(errors="replace").split("\n")
    except OSError:
        return None
    rows = [ln for ln in lines[:-1] if ln and not ln.startswith(header[0] + ",")]  # complete lines only
    if not rows or len(rows[-1].split(",")) != len(header):
        return None
    return dict(zip(header, rows[-1].split(","), strict=True))


class Progress:
    """Prints (to stderr) one line when the plant has taken its first step with the ECU, then one every
    ``every_s`` of wall time: simulated time of the planned duration, the gear, the speed over real time."""

    def __init__(
        self, truth: Path, duration_s: float, every_s: float = EVERY_S, out: Callable[[str], None] | None = None
    ) -> None:
        self.truth, self.duration_s, self.every_s = truth, duration_s, every_s
        self.out = out or (lambda line: print(line, file=sys.stderr, flush=True))
        self.start = time.monotonic()
        self.up_at: float | None = None
        self.t_up = 0.0
        self.next_at = 0.0
        self.lines = 0

    def tick(self) -> None:
        """Call often (every 0.1 s); prints when a line is due."""
        now = time.monotonic()
        if self.up_at is not None and now < self.next_at:
            return
        row = last_row(self.truth)
        if row is None or float(row.get("t_s", "0")) <= 0.0:
            return
        t_s = float(row["t_s"])
        if self.up_at is None:
            self.up_at, self.t_up, self.next_at = now, t_s, now + self.every_s
            self.out(f"hil_run: both nodes up after {now - self.start:.1f} s; the drive is running")
            return
        speed = (t_s - self.t_up) / (now - self.up_at) if now > self.up_at else 0.0
        self.out(
            f"hil_run: t = {t_s:.1f} s of {self.duration_s:g} s simulated ({100 * t_s / self.duration_s:.0f} %), "
            f"gear {row.get('gear', '?')}, {speed:.1f}x real time"
        )
        self.lines += 1
        self.next_at = now + self.every_s
