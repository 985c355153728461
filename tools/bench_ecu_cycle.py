#!/usr/bin/env python3
"""Benchmark: the ECU's per-cycle cost in realtime mode, and the 1 ms cycle lateness on this host.

Part 1 (cost): the real ECU closes the loop with the real plant (default scenario) for ``--cycles``
base cycles. Per cycle only the ECU's own work is timed, split in its three parts, exactly as the
realtime node does it: decode inputs (codec E2E check + decode + RxSupervisor), control (mapping +
``Ecu.step``), encode outputs (mapping + codec encode with counter/CRC of the messages due).
Target: median <= 100 us (a 1 ms cycle keeps 90 % headroom).

Part 2 (lateness): the same ECU work on a ``CycleClock`` at 1 ms for ``--lateness-cycles`` cycles
(sleeping to each deadline, or with ``--spin-us`` busy-waiting the last microseconds as a node with a core
of its own may), with ``cyclictest`` (rt-tests) running alongside for reference when it is installed.

    python tools/bench_ecu_cycle.py [--cycles 20000] [--lateness-cycles 5000]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Mapping
from typing import Any

from ecu import Ecu
from hilbus.bench import Bench
from hilbus.bus.codec import Codec
from hilbus.bus.supervision import RxSupervisor
from hilbus.cli.summary import lateness_line
from hilbus.contract import mapping
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.signals import FRESH, Commands, EcuStatus, InputAges, Measurements
from hilbus.runtime.clock import CycleClock
from hilbus.runtime.schedule import Schedule
from plant_emulator import Plant


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


def _line(name: str, values_s: list[float]) -> str:
    us = [v * 1e6 for v in values_s]
    return f"  {name:<16} p50 {statistics.median(us):7.1f} us   p99 {_pct(us, 0.99):7.1f} us   max {max(us):8.1f} us"


class EcuOverCodec:
    """A bench controller: the real ECU behind both nodes' codecs, as the realtime node runs it. Each
    :meth:`step` encodes the plant's frames due (untimed), then times the ECU's three parts (decode
    inputs, control, encode outputs) into :attr:`timings`, and returns the commands as the plant's codec
    decodes them (untimed)."""

    def __init__(self, ecu: Ecu) -> None:
        self.ecu = ecu
        self.pc, self.ec = Codec("PLANT"), Codec("ECU")
        self.plant_tx = Schedule.from_specs(self.pc.tx)
        self.ecu_tx = Schedule.from_specs(self.ec.tx)
        self.sup = RxSupervisor(self.ec, start=0.0)
        self.plant_sup = RxSupervisor(self.pc, start=0.0)
        self.k = 0
        self.timings: list[tuple[float, float, float]] = []

    def step(
        self, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False, elapsed: int = 1
    ) -> tuple[Commands, EcuStatus]:
        k, now = self.k, self.k * BASE_PERIOD_S
        sig = mapping.measurements_to_signals(m)
        frames = [self.pc.encode(n, sig[n]) for n in self.plant_tx.due(k)]  # plant side, untimed
        t0 = time.perf_counter()
        for msg in frames:  # ECU: decode inputs
            self.sup.on_frame(self.ec.decode(msg), now)
        t1 = time.perf_counter()
        self.sup.update(now)  # ECU: control
        seen = mapping.signals_to_measurements(self.sup.view(now))
        cmd, status = self.ecu.step(seen, mapping.input_ages(self.sup, now))
        t2 = time.perf_counter()
        out = {**mapping.commands_to_signals(cmd), **mapping.status_to_signals(status)}
        sent = [self.ec.encode(n, out[n]) for n in self.ecu_tx.due(k)]  # ECU: encode outputs
        t3 = time.perf_counter()
        for msg in sent:  # plant side, untimed
            self.plant_sup.on_frame(self.pc.decode(msg), now)
        self.k += 1
        self.timings.append((t1 - t0, t2 - t1, t3 - t2))
        return mapping.signals_to_commands(self.plant_sup.latest), status

    def signals(self) -> Mapping[str, Any]:
        return self.ecu.signals()


def _cyclictest(cycles: int) -> subprocess.Popen | None:
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    return subprocess.Popen(
        [exe, "-q", "-t1", "-i", "1000", "-l", str(cycles), "-h", "2000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _cyclictest_stats(out: str) -> dict[str, int] | None:
    """p50/p99 from cyclictest's histogram (-h) and its avg/max summary lines (microseconds)."""
    hist = [tuple(map(int, m.groups())) for m in re.finditer(r"^(\d+)\s+(\d+)\s*$", out, re.MULTILINE)]
    avg = re.search(r"Avg Latencies:\s*(\d+)", out)
    top = re.search(r"Max Latencies:\s*(\d+)", out)
    total = sum(n for _, n in hist)
    if not hist or avg is None or top is None or total == 0:
        return None
    overflow = re.search(r"Histogram Overflows:\s*(\d+)", out)
    total += int(overflow.group(1)) if overflow else 0
    stats = {"avg": int(avg.group(1)), "max": int(top.group(1))}
    for name, q in (("p50", 0.50), ("p99", 0.99)):
        seen, stats[name] = 0, stats["max"]
        for us, n in hist:
            seen += n
            if seen >= q * total:
                stats[name] = us
                break
    return stats


def _cost(bench: Bench, node: EcuOverCodec, cycles: int, scenario: str) -> None:
    """Part 1: the ECU's per-cycle cost, as fast as it runs."""
    bench.run(200)  # warm-up (first-call costs, JIT of the plant)
    node.timings.clear()
    bench.run(cycles)
    dec, ctl, enc = (list(part) for part in zip(*node.timings, strict=True))
    total = [sum(t) for t in node.timings]
    print(f"ECU cycle cost over {cycles} cycles of scenario {scenario!r} (no bus I/O):")
    for name, values in (("decode inputs", dec), ("control", ctl), ("encode outputs", enc), ("total", total)):
        print(_line(name, values))
    med = statistics.median(total) * 1e6
    print(
        f"  target median <= 100 us: {'met' if med <= 100 else 'NOT met'} ({med:.1f} us, "
        f"{100 - med / 10:.0f} % of a 1 ms cycle left)"
    )


def _lateness(bench: Bench, node: EcuOverCodec, cycles: int, spin_us: float) -> None:
    """Part 2: the same work on a 1 ms CycleClock, with cyclictest alongside when it is installed."""
    ct = _cyclictest(cycles)
    clock = CycleClock(BASE_PERIOD_S, spin_s=spin_us * 1e-6)
    clock.start()
    node.timings.clear()
    for _ in range(cycles):
        clock.wait()
        bench.step()
    costs = [sum(t) for t in node.timings]
    how = f"sleep to {spin_us:g} us before the deadline, then spin" if spin_us else "sleep to the deadline"
    print(f"realtime 1 ms loop with the ECU work, {cycles} cycles (CycleClock: {how}):")
    print("  " + lateness_line(clock.stats()))
    print(_line("cycle cost", costs))
    if ct is None:
        print("  cyclictest: not installed (apt-get install rt-tests), no kernel-latency reference in this run")
        return
    out, _ = ct.communicate()
    ref = _cyclictest_stats(out)
    if ref is None:
        print(f"  cyclictest output not understood: {out.strip()[-200:]}")
        return
    ours = clock.stats()
    print(
        f"  cyclictest alongside (1 ms, SCHED_OTHER, wake-up latency): p50 {ref['p50']} us, "
        f"p99 {ref['p99']} us, avg {ref['avg']} us, max {ref['max']} us"
    )
    p99 = ours["lateness_p99_s"] * 1e6
    print(f"  our 1 ms lateness p99 / cyclictest p99 = {p99:.0f} / {ref['p99']} us = {p99 / max(ref['p99'], 1):.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="ECU per-cycle cost and 1 ms cycle lateness")
    ap.add_argument("--cycles", type=int, default=20000, help="cycles for the cost measurement (>= 10000)")
    ap.add_argument("--lateness-cycles", type=int, default=5000, help="1 ms cycles for the lateness run")
    ap.add_argument("--scenario", default="default")
    ap.add_argument(
        "--spin-us", type=float, default=0.0, help="busy-wait before each deadline (as the nodes' --spin-us)"
    )
    args = ap.parse_args(argv)
    print(
        f"host: {platform.node()} {platform.machine()} {platform.release()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}"
    )
    node = EcuOverCodec(Ecu.create())
    bench = Bench(Plant.create(scenario=args.scenario), node)
    _cost(bench, node, args.cycles, args.scenario)
    _lateness(bench, node, args.lateness_cycles, args.spin_us)
    return 0


if __name__ == "__main__":
    sys.exit(main())
