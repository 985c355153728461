#!/usr/bin/env python3
"""Benchmark: lockstep throughput of the two-process bench on the udp bus, and where a step's time goes.

Runs the main job (``tools/hil_run.py``, default scenario, lockstep, no report) ``--runs`` times and prints
per run the loop's steps/s, x real time and µs per step (from the plant's summary line), the whole
command's wall time, and beside each the time of a reference loop (``for i in range(10_000_000): pass``)
measured just before, since this machine's speed varies from day to day and minute to minute.
``--vs TREE`` runs another checkout's code in turn with this one (A B A B ...), for an A/B on the same
minutes. ``--breakdown S`` then runs the two nodes once more for S simulated seconds with timers around
the per-frame and per-step work (codec, msgpack, syscalls, echoes, supervision, compute, truth, log) and
prints what each costs per step on each node (inclusive times, so nested rows overlap).

    python tools/bench_lockstep.py                       # 3 runs of the 45 s default drive
    python tools/bench_lockstep.py --runs 5 --vs /work/main --breakdown 10
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import re
import secrets
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
SUMMARY_RE = re.compile(r"plant lockstep: (\d+) steps, [\d.]+ s simulated in ([\d.]+) s wall")
STEP_S = 1e-3  #: lockstep base cycle (simulated) [s]
REFERENCE_N = 10_000_000

#: (module, attribute path, label): what the breakdown times; a missing one is skipped (other trees)
TIMED: tuple[tuple[str, str, str], ...] = (
    ("hilbus.bus.codec", "Codec.encode", "codec encode (E2E CRC, counter)"),
    ("hilbus.bus.codec", "Codec.decode", "codec decode (CRC, range)"),
    ("hilbus.bus.codec", "Codec.sequence", "codec counter check"),
    ("hilbus.runtime.endpoint", "Endpoint.send_message", "send a frame (pack + sendto + log queue)"),
    ("can.interfaces.udp_multicast.bus", "pack_message", "  msgpack pack (python-can)"),
    ("hilbus.runtime.endpoint", "pack_datagram", "  datagram pack (template)"),
    ("hilbus.runtime.endpoint", "Endpoint.recv", "receive loop (waiting included)"),
    ("hilbus.runtime.endpoint", "Endpoint._echo", "  own echo check"),
    ("hilbus.runtime.endpoint", "Endpoint._accept", "  accept a frame (echo test, log queue)"),
    ("msgpack", "unpackb", "  msgpack unpack"),
    ("can.message", "Message.__init__", "  can.Message built"),
    ("hilbus.runtime.lockstep", "_Framer.sort", "sort a frame (predecode on arrival)"),
    ("hilbus.runtime.lockstep", "_Framer.deliver", "deliver a step (counter check, supervision)"),
    ("hilbus.bus.supervision", "RxSupervisor.on_frame", "  supervision on_frame (E2E machine)"),
    ("hilbus.bus.supervision", "RxSupervisor.update", "supervision update (deadlines)"),
    ("ecu.node", "EcuApp.cycle", "ECU cycle (mapping + control)"),
    ("ecu.controller", "Ecu.step", "  control law"),
    ("plant_emulator.node", "PlantApp.cycle", "plant cycle (watchdog + physics + publish)"),
    ("plant_emulator.plant", "Plant.step", "  physics step"),
    ("plant_emulator.node", "PlantApp.after_send", "plant bookkeeping while the ECU computes"),
    ("plant_emulator.plant", "Plant.truth", "  true state read"),
    ("plant_emulator.node", "TruthRecorder.record", "  truth.csv row"),
    ("hilbus.runtime.endpoint", "Endpoint.flush_log", "bus log written while the peer computes"),
)
SOCKET_LABELS = {
    "recv_data": "syscall recv, a datagram",
    "recv_empty": "syscall recv, nothing (polling)",
    "sendto": "syscall sendto",
    "select": "select (blocking wait)",
}


# --- timed runs -----------------------------------------------------------------------------------------
def reference_loop_s() -> float:
    """Seconds for an empty 10 M-iteration Python loop: the machine's speed right now."""
    t0 = time.perf_counter()
    for _ in range(REFERENCE_N):
        pass
    return time.perf_counter() - t0


def tree_env(tree: Path) -> dict[str, str]:
    """The environment that runs ``tree``'s code (the venv is an editable install of one checkout)."""
    return {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{tree / 'tools'}"}


def timed_run(tree: Path, duration: float | None, out: Path) -> dict[str, float]:
    """One ``hil_run`` in lockstep: loop steps and wall time, the whole command's wall, the reference."""
    ref = reference_loop_s()
    cmd = [sys.executable, str(tree / "tools" / "hil_run.py"), "--no-report", "--quiet", "--out", str(out)]
    cmd += ["--duration", f"{duration:g}"] if duration else []
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, env=tree_env(tree), check=False)
    whole = time.monotonic() - t0
    found = SUMMARY_RE.search(done.stdout)
    if done.returncode != 0 or found is None:
        raise SystemExit(f"bench_lockstep: hil_run failed in {tree} (exit {done.returncode}): {done.stdout[-800:]}")
    steps, loop_s = int(found.group(1)), float(found.group(2))
    return {"steps": steps, "loop_s": loop_s, "whole_s": whole, "ref_s": ref}


def run_line(label: str, r: dict[str, float]) -> str:
    """One timed run as a line of figures."""
    sim = r["steps"] * STEP_S
    return (
        f"{label:<6} loop {r['steps'] / r['loop_s']:7.0f} steps/s  {sim / r['loop_s']:4.2f}x real time  "
        f"{1e6 * r['loop_s'] / r['steps']:5.0f} us/step | whole command {r['whole_s']:5.1f} s "
        f"({sim / r['whole_s']:4.2f}x) | reference loop {r['ref_s']:.2f} s"
    )


def median_line(label: str, runs: list[dict[str, float]]) -> str:
    """Medians of a tree's runs."""
    us = statistics.median(1e6 * r["loop_s"] / r["steps"] for r in runs)
    whole = statistics.median(r["whole_s"] for r in runs)
    ref = statistics.median(r["ref_s"] for r in runs)
    sim = runs[0]["steps"] * STEP_S
    return (
        f"median {label}: {1e6 / us:.0f} steps/s, {1e3 / us:.2f}x real time, {us:.0f} us/step; whole command "
        f"{whole:.1f} s ({sim / whole:.2f}x); reference loop {ref:.2f} s ({len(runs)} runs)"
    )


# --- breakdown: timers inside the node processes ----------------------------------------------------
class Timers:
    """Call counts and inclusive nanoseconds per label, dumped as JSON when the process ends."""

    def __init__(self) -> None:
        self.data: dict[str, list[int]] = {}

    def add(self, label: str, ns: int) -> None:
        entry = self.data.setdefault(label, [0, 0])
        entry[0] += 1
        entry[1] += ns

    def wrap(self, fn: Callable[..., Any], label: str) -> Callable[..., Any]:
        """``fn`` with its calls counted and timed under ``label``."""
        clock, add = time.perf_counter_ns, self.add

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                add(label, clock() - t0)

        return timed


class TimedSocket:
    """A socket proxy timing recv (with and without a datagram) and sendto; everything else passes through."""

    def __init__(self, sock: socket.socket, timers: Timers) -> None:
        self._sock, self._timers = sock, timers

    def recv(self, *args: Any) -> bytes:
        t0 = time.perf_counter_ns()
        try:
            data = self._sock.recv(*args)
        except BlockingIOError:
            self._timers.add("recv_empty", time.perf_counter_ns() - t0)
            raise
        self._timers.add("recv_data", time.perf_counter_ns() - t0)
        return data

    def sendto(self, *args: Any) -> int:
        t0 = time.perf_counter_ns()
        try:
            return self._sock.sendto(*args)
        finally:
            self._timers.add("sendto", time.perf_counter_ns() - t0)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


def instrument(timers: Timers) -> None:
    """Put the timers around what :data:`TIMED` names, the socket and select."""
    import importlib
    import select

    for module_name, path, label in TIMED:
        try:
            owner: Any = importlib.import_module(module_name)
            *parents, attr = path.split(".")
            for p in parents:
                owner = getattr(owner, p)
            setattr(owner, attr, timers.wrap(getattr(owner, attr), label))
        except (ImportError, AttributeError):
            continue
    select.select = timers.wrap(select.select, "select")
    from can.interfaces.udp_multicast.bus import GeneralPurposeUdpMulticastBus

    init = GeneralPurposeUdpMulticastBus.__init__

    def timed_init(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        self._socket = TimedSocket(self._socket, timers)

    GeneralPurposeUdpMulticastBus.__init__ = timed_init  # type: ignore[method-assign]


def node_main(node: str, timers_path: str, argv: list[str]) -> int:
    """Run ``ecu``/``plant-emulator`` with timers; their totals go to ``timers_path`` at exit."""
    timers = Timers()
    instrument(timers)
    atexit.register(lambda: Path(timers_path).write_text(json.dumps(timers.data)))
    if node == "ecu":
        from ecu.cli import main as ecu_main

        return ecu_main(argv)
    from plant_emulator.cli import main as plant_main

    return plant_main(argv)


def breakdown(tree: Path, duration: float, work: Path) -> tuple[dict[str, dict[str, list[int]]], int, float]:
    """Both nodes under timers for ``duration`` simulated seconds: (timers per node, steps, loop wall)."""
    from hilbus.bus.interface import free_udp_port

    bus = f"udp:{free_udp_port()}"
    me = [sys.executable, str(Path(__file__).resolve())]
    ecu_cmd = [*me, "--node", "ecu", "--timers", str(work / "ecu.json"), "--", "run", "--bus", bus]
    plant_cmd = [*me, "--node", "plant", "--timers", str(work / "plant.json"), "--", "run", "--bus", bus]
    plant_cmd += ["--timeout", "30", "--log", str(work / "bus.log"), "--report", str(work)]
    plant_cmd += ["--duration", f"{duration:g}"]
    env = tree_env(tree)
    env.setdefault("AMT_SECOC_KEY", secrets.token_hex(16))  # both nodes the same key (SecOC), as hil_run does
    ecu = subprocess.Popen([*ecu_cmd, "--mode", "lockstep"], env=env, stdout=subprocess.DEVNULL)
    plant = subprocess.run([*plant_cmd, "--mode", "lockstep"], env=env, capture_output=True, text=True, check=False)
    ecu.terminate()
    ecu.wait(timeout=30)
    found = SUMMARY_RE.search(plant.stdout)
    if found is None:
        raise SystemExit(f"bench_lockstep: breakdown run failed: {plant.stdout[-800:]}")
    data = {n: json.loads((work / f"{n}.json").read_text()) for n in ("plant", "ecu")}
    return data, int(found.group(1)), float(found.group(2))


def breakdown_lines(data: dict[str, dict[str, list[int]]], steps: int, loop_s: float) -> list[str]:
    """The breakdown table: per label and node, calls per step and µs per step (inclusive)."""
    labels = [label for _, _, label in TIMED] + list(SOCKET_LABELS)
    head = f"{'per step (timers on, inclusive)':<46} {'plant':>16} {'ECU':>16}"
    lines = [head, f"{'':<46} {'calls':>6} {'us':>9} {'calls':>6} {'us':>9}", "-" * len(head)]
    for label in labels:
        cells = []
        for node in ("plant", "ecu"):
            n, ns = data[node].get(label, (0, 0))
            cells.append(f"{n / steps:6.2f} {ns / 1e3 / steps:9.1f}" if n else f"{'':6} {'':>9}")
        if any(c.strip() for c in cells):
            lines.append(f"{SOCKET_LABELS.get(label, label):<46} {cells[0]} {cells[1]}")
    lines.append(f"step under timers: {1e6 * loop_s / steps:.0f} us ({steps} steps in {loop_s:.2f} s)")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="timed runs of each tree (default 3)")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's 45)")
    ap.add_argument(
        "--warmup",
        type=float,
        default=1.0,
        metavar="S",
        help="simulated seconds of an uncounted "
        "first run per tree (a new checkout compiles the plant's JIT kernel on its first run; 0: none)",
    )
    ap.add_argument("--vs", default=None, metavar="TREE", help="another checkout to time in turn with this one")
    ap.add_argument("--breakdown", type=float, default=0.0, metavar="S", help="simulated seconds under timers")
    ap.add_argument("--node", choices=("ecu", "plant"), help=argparse.SUPPRESS)
    ap.add_argument("--timers", help=argparse.SUPPRESS)
    args, rest = ap.parse_known_args(argv)
    if args.node:
        return node_main(args.node, args.timers, rest[1:] if rest[:1] == ["--"] else rest)
    trees = {"this": REPO} | ({"vs": Path(args.vs).resolve()} if args.vs else {})
    print(f"python {sys.version.split()[0]}, load average {os.getloadavg()[0]:.2f}; trees: {trees}")
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
    with tempfile.TemporaryDirectory(prefix="bench_lockstep-") as tmp:
        for label, tree in trees.items() if args.warmup > 0 else ():
            timed_run(tree, args.warmup, Path(tmp) / f"{label}-warmup")
        for i in range(args.runs):
            for label, tree in trees.items():
                r = timed_run(tree, args.duration, Path(tmp) / f"{label}-{i}")
                runs[label].append(r)
                print(run_line(label, r), flush=True)
        for label, rs in runs.items():
            if rs:
                print(median_line(label, rs))
        if args.breakdown > 0:
            for label, tree in trees.items():
                work = Path(tmp) / f"breakdown-{label}"
                work.mkdir()
                print(f"\nbreakdown of {label} ({tree}), reference loop {reference_loop_s():.2f} s:")
                print("\n".join(breakdown_lines(*breakdown(tree, args.breakdown, work))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
