"""The very same kernel runs with and without Numba (PLANT_EMULATOR_JIT=0) and gives the same result."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

PROBE = Path(__file__).with_name("jit_probe.py")


def _run(jit: str) -> dict:
    env = dict(os.environ, PLANT_EMULATOR_JIT=jit)
    out = subprocess.run(
        [sys.executable, str(PROBE), "1500"], env=env, capture_output=True, text=True, timeout=120, check=True
    )
    return json.loads(out.stdout)


def test_jit_and_pure_python_agree():
    a, b = _run("1"), _run("0")
    assert a["jit"] is True and b["jit"] is False
    assert [k for _, k in a["events"]] == [k for _, k in b["events"]] and a["events"]
    assert np.allclose([t for t, _ in a["events"]], [t for t, _ in b["events"]], rtol=0, atol=1e-12)
    assert a["z"] == b["z"]
    xa, xb = np.array(a["x"]), np.array(b["x"])
    assert np.allclose(xa, xb, rtol=1e-9, atol=1e-12)
