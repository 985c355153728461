"""The ECU knows the car only through its calibration and the bus: it never reads the plant's code or data
(beside the import check of tests/ecu/test_bench_cli.py).

Two independent checks: the ``ecu`` package's sources name neither the plant package nor its data files,
and an ECU built and stepped in a fresh interpreter where ``plant_emulator`` cannot be imported at all
still runs (an import hidden behind a function would fail there, which a text search could miss)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import ecu

ECU_DIR = Path(ecu.__file__).resolve().parent
FORBIDDEN = ("plant_emulator", "plant.toml", "data/scenarios", "data/sensors")


def test_the_ecu_sources_and_calibration_name_nothing_of_the_plant():
    hits = [
        f"{p.relative_to(ECU_DIR)}: {word}"
        for p in sorted(ECU_DIR.rglob("*"))
        if p.suffix in (".py", ".toml")
        for word in FORBIDDEN
        if word in p.read_text()
    ]
    assert hits == []


def test_an_ecu_runs_where_the_plant_package_cannot_be_imported():
    code = (
        "import sys\n"
        "sys.modules['plant_emulator'] = None  # any import of it raises ImportError\n"
        "from ecu import Ecu\n"
        "from hilbus.contract.signals import Measurements\n"
        "e = Ecu.create()\n"
        "m = Measurements(84.0, 0.0, 0.0, 0.02, 2.7e6, 0.0, 1, 0, 0.0, 0)\n"
        "for _ in range(50):\n"
        "    cmd, st = e.step(m)\n"
        "assert 'plant_emulator' not in [n for n, mod in sys.modules.items() if mod is not None]\n"
        "print(0.0 <= cmd.solenoid_current <= 2.0, int(st.phase))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "0"]  # STANDBY (pedal released), a current in the valve's range
