"""Helpers for the node tests: run the CLIs as subprocesses, read candump -L logs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def cli(module: str, *args: str, timeout: float = 60.0, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m <module> args`` (the same code as the installed entry points) and capture output."""
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or REPO,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def popen(module: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def read_candump(path: Path) -> list[tuple[float, int, bytes, str]]:
    """(timestamp, id, data, direction flag) per line of a candump -L log; raises on a malformed line."""
    frames = []
    for line in Path(path).read_text().splitlines():
        if not line.startswith("("):
            continue
        parts = line.split()
        ts = float(parts[0].strip("()"))
        ident, _, data = parts[2].partition("#")
        frames.append((ts, int(ident, 16), bytes.fromhex(data), parts[3] if len(parts) > 3 else ""))
    return frames
