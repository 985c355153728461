"""The command lines behave like commands: ``--version`` on each, ``python -m ecu`` and ``python -m
plant_emulator`` run, every console script of pyproject.toml names a callable that exists, and the main
job's progress lines come from the tail of the truth.csv being written (a partial last line is skipped)."""

from __future__ import annotations

import importlib
import subprocess
import sys
import tomllib

import pytest

from amt_hil.progress import Progress, last_row
from hilbus.cli.runinfo import package_version
from tests.nodes.nodetools import REPO


@pytest.mark.parametrize(("module", "prog"), [("ecu", "ecu"), ("plant_emulator", "plant-emulator")])
def test_python_m_runs_the_command_and_says_its_version(module, prog):
    proc = subprocess.run(
        [sys.executable, "-m", module, "--version"], capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"{prog} {package_version() or '(not installed)'}")
    bad = subprocess.run([sys.executable, "-m", module, "fly"], capture_output=True, text=True, timeout=60, check=False)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_every_console_script_names_a_callable_with_a_version_option(capsys):
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert {"ecu", "plant-emulator", "amt-hil", "amt-report"} <= set(scripts)
    for name, target in scripts.items():
        module, func = target.split(":")
        main = getattr(importlib.import_module(module), func)
        with pytest.raises(SystemExit) as exit_info:
            main(["--version"])
        assert exit_info.value.code == 0, name
        out = capsys.readouterr().out.strip().splitlines()
        assert len(out) == 1 and f" {package_version() or '(not installed)'}" in out[0], name


def _row(k: int, gear: int) -> str:
    return f"{k},{k * 1e-3!r},{gear},slipping\n"


def test_progress_reads_the_last_complete_row(tmp_path):
    path = tmp_path / "truth.csv"
    path.write_text("step,t_s,gear,mode\n")
    assert last_row(path) is None  # header only: the nodes are not up
    with open(path, "a") as f:
        f.writelines(_row(k, 1 + k // 3000) for k in range(1, 4001))
        f.write("4001,4.001,2,sli")  # a row being written
    assert last_row(path) == {"step": "4000", "t_s": "4.0", "gear": "2", "mode": "slipping"}
    lines: list[str] = []
    prog = Progress(path, duration_s=8.0, every_s=0.0, out=lines.append)
    prog.tick()
    prog.tick()
    assert lines[0].startswith("hil_run: both nodes up after")
    assert lines[1].startswith("hil_run: t = 4.0 s of 8 s simulated (50 %), gear 2")
