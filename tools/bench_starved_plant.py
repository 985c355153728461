#!/usr/bin/env python3
"""Benchmark, in process and deterministic: the default drive on a plant starved of CPU, against the unstarved.

The plant is :class:`hilbus.bench.PausingPlant` (seeded: late frames, short skips, 5-100 ms stalls; by default
the realtime benchmark's most starved plant beside a CPU hog), the ECU the packaged one, once on the plant's
cycles (``InputAges.plant_cycle``, what the bus node gives it) and once on its own clock (``plant_cycle``
None: the ECU before the plant's time base). Per seed: shifts complete, RX fault seen, and the worst
deviation of E_d and of the strict dt from the unstarved run; a run passes as a realtime run does in
``tools/bench_realtime.py`` (every shift complete, E_d and dt within 10 %).

    python tools/bench_starved_plant.py [--seeds 12] [--scenario default] [--late-per-s 278] [--skip-per-s 15]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

from amt_hil.closed_loop import run_closed_loop
from hilbus.bench import PauseProfile
from hilbus.contract.signals import Fault
from plant_emulator.kpi import ShiftKpi

TOLERANCE = 0.10  #: issue 8's pass criterion (E_d and dt within 10 % of lockstep)


def worst(kpis: list[ShiftKpi], ref: list[ShiftKpi], field: str) -> tuple[float, str]:
    """The largest relative deviation of ``field`` from the reference over the complete shifts, and its shift."""
    devs = [(getattr(k, field) / getattr(r, field) - 1.0, k.name) for k, r in zip(kpis, ref, strict=True) if k.complete]
    return max(devs, key=lambda d: abs(d[0]), default=(math.nan, "-"))


def row(label: str, seed: int, kpis: list[ShiftKpi], ref: list[ShiftKpi], faults: int) -> tuple[str, bool]:
    """One table line and whether the run passes."""
    complete = sum(k.complete for k in kpis)
    e_d, e_at = worst(kpis, ref, "E_d")
    dt, dt_at = worst(kpis, ref, "dt_gear_in")
    ok = complete == len(ref) and abs(e_d) <= TOLERANCE and abs(dt) <= TOLERANCE
    rx = "yes" if faults & Fault.RX_TIMEOUT else "no"
    line = (
        f"{label:<12} {seed:>4} {complete:>3}/{len(ref)} {rx:>8} {100 * e_d:>+8.1f} % {e_at:<4} "
        f"{100 * dt:>+8.1f} % {dt_at:<4} {'pass' if ok else 'FAIL'}"
    )
    return line, ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=12, help="seeds 0..N-1 (default 12)")
    ap.add_argument("--scenario", default="default")
    base = PauseProfile()
    ap.add_argument("--late-per-s", type=float, default=base.late_per_s, help="late frames per plant second")
    ap.add_argument("--skip-per-s", type=float, default=base.skip_per_s, help="skips of 1-3 cycles per second")
    ap.add_argument("--pause-per-s", type=float, default=base.pause_per_s, help="5-100 ms stalls per second")
    args = ap.parse_args(argv)
    profile = dataclasses.replace(
        base, late_per_s=args.late_per_s, skip_per_s=args.skip_per_s, pause_per_s=args.pause_per_s
    )
    t0 = time.monotonic()
    ref = run_closed_loop(args.scenario).kpis
    print(f"scenario {args.scenario}, starved plant: {profile}")
    print("unstarved: " + ", ".join(f"{k.name} E_d {k.E_d:.0f} J dt {k.dt_gear_in:.3f} s" for k in ref))
    print(f"{'ECU clock':<12} {'seed':>4} {'shifts':>5} {'RX fault':>8} {'worst E_d':>10} {'':<4} {'worst dt':>10}")
    passes = {}
    for label, count in (("own (before)", False), ("plant cycles", True)):
        passes[label] = 0
        for seed in range(args.seeds):
            res = run_closed_loop(args.scenario, pauses=dataclasses.replace(profile, seed=seed, count=count))
            line, ok = row(label, seed, res.kpis, ref, res.faults)
            passes[label] += ok
            print(line, flush=True)
    for label, n in passes.items():
        print(f"{label}: {n} of {args.seeds} pass (all shifts complete, E_d and dt within 10 %)")
    print(f"({time.monotonic() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
