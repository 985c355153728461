#!/usr/bin/env python3
"""Benchmark: the default drive in realtime, run after run, against one lockstep run.

Runs the main job (``tools/hil_run.py``: ECU and plant as two processes on the host-local udp bus) once in
lockstep, then ``--runs`` times in realtime, and prints per run: the five shifts' E_d and engagement time
beside lockstep, completion, stalls, the ECU's receive fault episodes (as it reported them in ECU_Status),
the plant's and the ECU's 1 ms lateness p50/p99/max, overruns and skipped cycles, and cyclictest beside
it where rt-tests is installed. A run passes when all five shifts complete, nothing stalls, and every
shift's E_d and engagement time are within ``--tolerance`` (default 10 %) of lockstep, the engagement time
in both readings (strict: new gear in -> lock-up, printed; and from the first clutch torque).

``--neighbour`` starts one unrelated CPU-bound process for the length of each realtime run (stopped by
its PID afterwards): the case of a laptop compiling something beside the bench.

    python tools/bench_realtime.py                    # 10 runs, idle host
    python tools/bench_realtime.py --neighbour        # 10 runs beside a CPU hog
    python tools/bench_realtime.py --runs 3 --cpus none
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
HIL_RUN = REPO / "tools" / "hil_run.py"
SHIFTS = ("N-1", "1-2", "2-3", "3-4", "4-5")
_LATE = re.compile(r"lateness p50 (\d+) µs, p99 (\d+) µs, max (\d+) µs, overruns (\d+), skipped (\d+)")
_CYCLIC = re.compile(r"cyclictest alongside .*p99 (\d+) µs, avg (\d+) µs, max (\d+) µs")


def _hil_run(mode: str, out: Path, extra: list[str]) -> tuple[int, str]:
    proc = subprocess.run(
        [sys.executable, str(HIL_RUN), "--mode", mode, "--out", str(out), "--no-report", *extra],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return proc.returncode, proc.stdout + proc.stderr


def _kpis(out: Path) -> dict[str, dict]:
    path = out / "run.json"
    if not path.exists():
        return {}
    return {k["name"]: k for k in json.loads(path.read_text())["kpis"]}


def _lateness(text: str) -> tuple[int, ...] | None:
    m = _LATE.search(text)
    return tuple(int(g) for g in m.groups()) if m else None


def _rel(a: float | None, b: float | None) -> float:
    if a is None or b is None or not math.isfinite(a) or not math.isfinite(b):
        return math.inf
    return abs(a - b) / max(abs(b), 1e-9)


def _strict(k: dict) -> float | None:
    """The strict engagement time [s]: new gear in (launch: pedal press) -> lock-up, from a run.json row."""
    t_in, t_lk = k.get("t_gear_in"), k.get("t_lockup")
    return None if t_in is None or t_lk is None else t_lk - t_in


def _dt_dev(kpis: dict[str, dict], ref: dict[str, dict]) -> float:
    """The worst relative deviation from lockstep of either engagement-time reading (strict and from the
    first clutch torque), over the shifts."""
    worst = 0.0
    for s in SHIFTS:
        k, r = kpis.get(s, {}), ref[s]
        worst = max(worst, _rel(_strict(k), _strict(r)), _rel(k.get("dt_engagement"), r["dt_engagement"]))
    return worst


def _row(i: int, out: Path, text: str, ref: dict[str, dict], tol: float) -> tuple[str, bool]:
    run = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    kpis = _kpis(out)
    complete = sum(1 for s in SHIFTS if kpis.get(s, {}).get("complete"))
    stalls = sum(1 for s in SHIFTS if kpis.get(s, {}).get("stall"))
    e_d = max((_rel(kpis.get(s, {}).get("E_d"), ref[s]["E_d"]) for s in SHIFTS), default=math.inf)
    dt = _dt_dev(kpis, ref) if kpis else math.inf
    episodes = run.get("ecu", {}).get("fault_episodes", "?")
    plant_late = _lateness(text.split("plant-emulator: done")[0]) or (0,) * 5
    ecu_line = next((ln for ln in text.splitlines() if ln.startswith("ecu cycle")), "")
    ecu_late = _lateness(ecu_line) or (0,) * 5
    cyc = _CYCLIC.search(text)
    ok = complete == len(SHIFTS) and stalls == 0 and e_d <= tol and dt <= tol
    rows = [kpis.get(s, {}) for s in SHIFTS]
    per_shift = " ".join(f"{r.get('E_d') or math.nan:5.0f}/{_strict(r) or math.nan:.3f}" for r in rows)
    line = (
        f"{i:>3} {per_shift}  {complete}/5 {stalls:>3} {episodes!s:>4} {e_d * 100:6.1f} {dt * 100:6.1f}  "
        f"{plant_late[0]:>4}/{plant_late[1]:>5}/{plant_late[2]:>6} {plant_late[3]:>5} {plant_late[4]:>5}  "
        f"{ecu_late[1]:>5}/{ecu_late[2]:>6}  "
        f"{(cyc.group(1) + '/' + cyc.group(3)) if cyc else '-':>11}  {'pass' if ok else 'FAIL'}"
    )
    return line, ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--neighbour", action="store_true", help="one CPU-bound process beside each realtime run")
    ap.add_argument("--cpus", default="auto", help="passed to hil_run --cpus (auto, none, P,E)")
    ap.add_argument("--rt-priority", type=int, default=None, help="passed to hil_run (SCHED_FIFO)")
    ap.add_argument("--tolerance", type=float, default=0.10, help="E_d and engagement time vs lockstep")
    ap.add_argument("--out", default=None, help="folder for the runs (default runs/bench-realtime-<time>)")
    args = ap.parse_args(argv)
    out = Path(args.out or f"runs/bench-realtime-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    extra = ["--scenario", args.scenario, "--cpus", args.cpus]
    if args.rt_priority is not None:
        extra += ["--rt-priority", str(args.rt_priority)]
    print(
        f"host: {platform.node()} {platform.machine()} {platform.release()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f} at the start"
    )
    print(
        f"scenario {args.scenario}, realtime runs {args.runs}, CPUs {args.cpus}, "
        f"{'SCHED_FIFO ' + str(args.rt_priority) if args.rt_priority else 'SCHED_OTHER'}, "
        f"{'one CPU-bound neighbour' if args.neighbour else 'no neighbour'}"
    )
    code, text = _hil_run("lockstep", out / "lockstep", ["--scenario", args.scenario])
    ref = _kpis(out / "lockstep")
    if code != 0 or any(not ref.get(s, {}).get("complete") for s in SHIFTS):
        print(f"lockstep reference failed (exit {code}): {text[-500:]}")
        return 1
    print(
        "lockstep E_d [J] / dt (gear in -> lock-up) [s]: "
        + "  ".join(f"{s} {ref[s]['E_d']:.0f}/{_strict(ref[s]) or math.nan:.3f}" for s in SHIFTS)
    )
    print(
        f"{'run':>3} {'E_d [J] / dt [s] per shift: ' + ' '.join(SHIFTS):<64}  done stl epis  dE_d%   dt%  "
        f"plant p50/p99/max [µs] ovr  skip  ecu p99/max    cyclic p99/max"
    )
    passed = 0
    for i in range(1, args.runs + 1):
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.neighbour else None
        try:
            code, text = _hil_run("realtime", out / f"rt{i:02d}", extra)
        finally:
            if hog is not None:
                os.kill(hog.pid, 9)
                hog.wait()
        line, ok = _row(i, out / f"rt{i:02d}", text, ref, args.tolerance)
        print(line + ("" if code == 0 else f"  (hil_run exit {code})"), flush=True)
        passed += ok
    print(
        f"{passed} of {args.runs} realtime runs complete all five shifts without a stall, with E_d and "
        f"engagement time within {args.tolerance:.0%} of lockstep"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
