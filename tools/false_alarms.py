#!/usr/bin/env python3
"""False alarms of the receive supervision over N nominal lockstep cycles (issue 11: 0 in 10^6).

Runs the main job (``tools/hil_run.py``, both nodes as processes on the host-local udp bus, lockstep) for
``--cycles`` 1 ms cycles with no fault injected (the default drive, then cruising in 5th), then counts on
both nodes everything the E2E / SecOC / deadline supervision flagged: rejected frames by reason (length,
CRC, repeated or jumping counter, range, refused while INVALID, MAC, replay), counter gaps, INVALID
transitions, receive timeouts, foreign frames on own ids, contract mismatch, cross-talk, and the ECU's
receive fault episodes. Every one of them is a false alarm here. Prints the counts and exits 1 if any.

    python tools/false_alarms.py --cycles 20000        # a quick look (~1 min)
    nice -n 10 python tools/false_alarms.py            # 10^6 cycles (1000 s simulated)
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: the traffic table's counter columns (hilbus.cli.summary.traffic_table) after "sent recv"
COLUMNS = ("lost", "e2e", "tmo", "len", "crc", "rep", "jmp", "rng", "inv", "mac", "rpl")
_RX_ROW = re.compile(r"^(\w+)\s+0x[0-9a-f]+\s+rx\s+(\d+)((?:\s+\d+){11})\s*$")


def console_counts(text: str) -> Counter[str]:
    """Alarm counts from a node's exit summary: its traffic table's rx rows, foreign frames, fault episodes."""
    counts: Counter[str] = Counter()
    rows = 0
    for line in text.splitlines():
        row = _RX_ROW.match(line)
        if row:
            rows += 1
            for column, value in zip(COLUMNS, row.group(3).split(), strict=True):
                counts[column] += int(value)
        elif line.startswith("foreign frames on own ids"):
            counts["foreign"] += sum(int(n) for n in re.findall(r"×(\d+)", line))
        elif m := re.search(r"receive fault episodes (\d+)", line):
            counts["fault episodes"] = max(counts["fault episodes"], int(m.group(1)))
        elif "cross-talk" in line or "contract mismatch" in line or "second sender" in line:
            counts["refusal"] += 1
    if rows == 0:
        raise SystemExit("false_alarms: no traffic table in the node's console output (did the run start?)")
    return counts


def plant_counts(run: dict) -> Counter[str]:
    """The plant's run.json: its E2E summary and receive timeouts (the traffic table holds the rest)."""
    e2e = run["e2e"]
    counts: Counter[str] = Counter()
    counts["foreign (run.json)"] = sum(e2e["foreign"].values())
    counts["refusal (run.json)"] = int(bool(e2e["contract_mismatch"])) + int(bool(e2e["cross_talk"]))
    counts["INVALID (run.json)"] = sum(m["invalid"] for m in e2e["messages"].values())
    counts["tmo (run.json)"] = sum(m["timeouts"] for name, m in run["rx"].items() if not name.startswith("HIL_"))
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=1_000_000, help="1 ms lockstep cycles (default 10^6)")
    ap.add_argument("--out", default=None, help="run folder (default: a temporary one, removed)")
    args = ap.parse_args(argv)
    if args.cycles < 1:
        print(f"false_alarms: --cycles {args.cycles}: give a positive number of cycles", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="amt-false-alarms-") as tmp:
        out = Path(args.out or tmp)
        cmd = [sys.executable, str(REPO / "tools" / "hil_run.py"), "--mode", "lockstep"]
        cmd += ["--duration", f"{args.cycles / 1000:g}", "--out", str(out), "--no-report", "--quiet"]
        done = subprocess.run([*cmd, "--timeout", "120"], capture_output=True, text=True)
        if done.returncode != 0:
            print(f"false_alarms: the run failed (exit {done.returncode}): {done.stderr.strip()[-300:]}")
            return 1
        run = json.loads((out / "run.json").read_text())
        nodes = {name: console_counts((out / f"{name}-console.txt").read_text()) for name in ("plant", "ecu")}
        nodes["plant"].update(plant_counts(run))  # (update keeps the zero counts, + would drop them)
    steps = run.get("plant_steps") or run.get("cycles")
    print(f"nominal lockstep run: {steps} cycles; alarms per node (every one is a false alarm)")
    kinds = sorted({k for c in nodes.values() for k in c})
    print(f"{'alarm':24} " + " ".join(f"{n:>8}" for n in nodes))
    for kind in kinds:
        print(f"{kind:24} " + " ".join(f"{nodes[n][kind]:8d}" for n in nodes))
    total = sum(sum(c.values()) for c in nodes.values())
    print(f"false alarms: {total} in {steps} cycles (target: 0 in 10^6)")
    return 0 if total == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
