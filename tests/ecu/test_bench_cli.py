"""The closed-loop bench's CLI and the ECU's isolation from the plant."""

import ast
import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "closed_loop.py"), *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_bad_input_is_a_one_line_error_with_exit_code_2():
    for args in (
        ["--clutch", "rusty"],
        ["--scenario", "no_such_drive"],
        ["--duration", "-1"],
        ["--calibration", "/nonexistent/cal.toml"],
    ):
        r = _run(*args)
        assert r.returncode == 2, args
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)


def test_short_run_prints_the_table_and_writes_the_csv(tmp_path):
    out = tmp_path / "run.csv"
    r = _run("--scenario", "default", "--duration", "3", "--csv", str(out))
    assert r.returncode == 0, r.stderr
    assert "N-1" in r.stdout and "E_d paper" in r.stdout
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3000
    for col in ("true_t", "true_omega_e", "true_T_c", "ecu_phase", "ecu_T_c_hat", "ecu_x_c_ref", "cmd_current"):
        assert col in rows[0]


def test_ecu_never_imports_the_plant():
    for path in (ROOT / "ecu").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n.split(".")[0] in ("plant_emulator", "tools", "amt_hil") for n in names), (path, names)


def test_a_drive_whose_shifts_do_not_all_complete_exits_1_and_says_which():
    # a synchronizer with no torque cannot bring the gearbox to 2nd's speed: the 1-2 upshift the scenario asks
    # for can physically not engage (whatever the ECU does); a cut-short run (--duration) is not a failure
    r = _run("--scenario", "launch_1_2", "--set", "gearbox.synchro_max_torque_nm=0")
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("closed_loop: ") and "1-2 gear not in" in last and "did not complete" in last
    assert "status" in r.stdout  # the table says why, row by row
    assert _run("--scenario", "launch_1_2", "--duration", "3").returncode == 0
