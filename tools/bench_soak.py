#!/usr/bin/env python3
"""Benchmark: a long lockstep run of both nodes as two processes on the udp bus, for memory and false faults.

Runs the main job (``tools/hil_run.py``) in lockstep for ``--hours`` of simulated time (default 1: the
default drive, then cruising in 5th) and samples the resident memory (RSS) of both node processes every
``--sample-s`` seconds of wall time. Prints the RSS at 10 % of the run and at its end for each node and the
growth between them (flat = within 5 %), the lockstep speed, the ECU's receive fault episodes as it
reported them at the end (the target: zero in 10^6 cycles and more), and whether the bus log and the
truth file are complete (one truth row per step, every step's HIL_Step marker in the log).

    python tools/bench_soak.py                 # one simulated hour (~12 min at 5x real time)
    python tools/bench_soak.py --hours 0.1     # a quick look
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MARKER_ID = " 7F0#"  #: HIL_Step in a candump -L line


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _nodes(parent: int) -> dict[str, int]:
    """PIDs of the hil_run child processes, by node ("ecu", "plant")."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) != parent:
            continue
        text = b" ".join(cmd).decode(errors="replace")
        if "ecu.cli" in text:
            out["ecu"] = int(entry.name)
        elif "plant_emulator.cli" in text:
            out["plant"] = int(entry.name)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=1.0, help="simulated hours")
    ap.add_argument("--sample-s", type=float, default=2.0, help="RSS sampling period [s of wall time]")
    ap.add_argument("--out", default=None, help="run folder (default runs/soak-<time>)")
    args = ap.parse_args(argv)
    out = Path(args.out or f"runs/soak-{time.strftime('%Y%m%d-%H%M%S')}")
    duration = args.hours * 3600.0
    steps = round(duration / 1e-3)
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [
            sys.executable,
            str(REPO / "tools" / "hil_run.py"),
            "--mode",
            "lockstep",
            "--duration",
            f"{duration:g}",
            "--out",
            str(out),
            "--timeout",
            "60",
            "--no-report",  # the soak measures the nodes; amt-report makes the report afterwards if wanted
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    samples: dict[str, list[tuple[float, int]]] = {"ecu": [], "plant": []}
    pids: dict[str, int] = {}
    while proc.poll() is None:
        time.sleep(args.sample_s)
        pids = pids if len(pids) == 2 else _nodes(proc.pid)
        for node, pid in pids.items():
            rss = _rss_kb(pid)
            if rss is not None:
                samples[node].append((time.monotonic() - t0, rss))
    text = proc.stdout.read() if proc.stdout else ""
    wall = time.monotonic() - t0
    print(
        f"lockstep soak: {args.hours:g} h simulated ({steps} steps) in {wall:.0f} s wall "
        f"({duration / wall:.1f}x real time including start-up), hil_run exit {proc.returncode}"
    )
    for node, series in samples.items():
        if len(series) < 10:
            print(f"  {node}: too few RSS samples ({len(series)})")
            continue
        early = series[len(series) // 10][1]
        end = series[-1][1]
        peak = max(r for _, r in series)
        print(
            f"  {node:<5} RSS at 10 % of the run {early / 1024:7.1f} MiB, at the end {end / 1024:7.1f} MiB, "
            f"peak {peak / 1024:7.1f} MiB: growth {100 * (end - early) / early:+.2f} % "
            f"({'flat' if abs(end - early) <= 0.05 * early else 'NOT flat'} within 5 %)"
        )
    run = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    print(
        f"  ECU receive fault episodes in {run.get('plant_steps', 0)} cycles: "
        f"{run.get('ecu', {}).get('fault_episodes', '?')}; plant steps {run.get('plant_steps')} of {steps}"
    )
    rows = sum(1 for _ in (out / "truth.csv").open("rb")) - 1 if (out / "truth.csv").exists() else 0
    markers = 0
    if (out / "bus.log").exists():
        with (out / "bus.log").open() as f:
            markers = sum(1 for line in f if MARKER_ID in line)
    print(
        f"  truth.csv {rows} rows (expected {steps + 1}): {'complete' if rows == steps + 1 else 'INCOMPLETE'}; "
        f"bus.log HIL_Step markers {markers} (>= {steps} expected): "
        f"{'complete' if markers >= steps else 'INCOMPLETE'}"
    )
    if proc.returncode != 0:
        print(text[-2000:])
    return 0 if proc.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
