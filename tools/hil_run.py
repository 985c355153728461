#!/usr/bin/env python3
"""The bench's main job, no vcan needed: ECU and plant emulator as two processes on the host-local
udp bus (fresh port, hop_limit=0), the default five-upshift scenario in lockstep.

Prints the per-shift KPI table and writes a run folder (default ``runs/<UTC timestamp>/``):
``bus.log`` (candump -L format, every frame of both nodes, stamped with the simulated step time),
``truth.csv`` (the plant's true states per step on the same time base), ``events.csv``, ``kpi.csv`` /
``kpi.txt``, ``runinfo.json`` (what reproduces the run) and the two nodes' console output.
Ctrl-C stops both nodes cleanly; their logs are complete.

    python tools/hil_run.py                       # default scenario, lockstep
    python tools/hil_run.py --scenario launch_1_2 --out runs/quick
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from hilbus.bus.interface import free_udp_port
from hilbus.bus.codec import DEFAULT_DBC
from hilbus.cli.runinfo import FileRef, RunInfo, write_runinfo

EXIT_USAGE = 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hil_run", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--scenario",
        default="default",
        metavar="FILE|NAME",
        help="scenario name or TOML file (default: default, launch + four upshifts)",
    )
    p.add_argument("--clutch", choices=("new", "medium", "high"), default="new", help="clutch wear state")
    p.add_argument("--calibration", default=None, metavar="FILE", help="ECU calibration TOML")
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="simulated seconds (default: scenario)"
    )
    p.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="timing mode of both nodes (default: lockstep, deterministic and as fast as possible)",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="run folder (default: runs/<UTC timestamp>)")
    p.add_argument("--port", type=int, default=None, help="udp port (default: a free one)")
    p.add_argument(
        "--timeout",
        type=float,
        default=20.0,
        metavar="S",
        help="the plant gives up when the ECU is silent this long (default 20)",
    )
    p.add_argument("--transport", default=None, metavar="FILE",
                   help="transport faults for both nodes: a TOML file with a [transport] table (default: the "
                   "scenario's own [transport] table, if it has one)")
    rt = p.add_argument_group("realtime host settings (passed to both nodes)")
    rt.add_argument("--cpus", default="auto", metavar="P,E|auto|none",
                    help="CPUs for the plant and the ECU (default auto: two different ones where at least four are "
                    "available, else left to the scheduler; none: never pin)")
    rt.add_argument("--rt-priority", type=int, default=None, metavar="N", help="SCHED_FIFO priority for both nodes")
    rt.add_argument("--mlock", action="store_true", help="lock both nodes' memory")
    return p


def _cpus(spec: str) -> tuple[int, int] | None:
    """(plant CPU, ECU CPU) or None. 'auto' pins the two nodes to different CPUs only where at least four are
    available: on two, a pinned node shares its CPU with whatever else runs and cannot move away from it
    (measured beside one CPU-bound process: ECU lateness p99 3-3.8 ms pinned, 0.1-0.4 ms left to the
    scheduler; docs/bus-usage.md)."""
    if spec == "none":
        return None
    if spec == "auto":
        allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        return (allowed[0], allowed[1]) if len(allowed) >= 4 else None
    try:
        plant, ecu = (int(x) for x in spec.split(","))
    except ValueError:
        raise SystemExit(f"hil_run: --cpus {spec!r}: give two CPU numbers, e.g. --cpus 0,1, or auto / none") from None
    return plant, ecu


def _pump(stream, sinks: list, prefix: str = "") -> None:
    """Copy a child's output line by line to the sinks (our stdout and/or its console file)."""
    for line in iter(stream.readline, ""):
        for sink in sinks:
            sink.write(prefix + line if sink is sys.stdout and prefix else line)
            sink.flush()
    stream.close()


def _start(
    cmd: list[str], console: Path, echo: bool, prefix: str
) -> tuple[subprocess.Popen, threading.Thread, object]:
    f = open(console, "w")
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
        cwd=REPO,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    sinks = [f, sys.stdout] if echo else [f]
    t = threading.Thread(target=_pump, args=(proc.stdout, sinks, prefix), daemon=True)
    t.start()
    return proc, t, f


def _stop(proc: subprocess.Popen, grace_s: float = 10.0) -> int:
    """SIGTERM (a running node finishes its step and closes its logs, like on Ctrl-C), SIGKILL if stuck."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()


def _scenario_transport_file(scenario: str) -> str | None:
    """The scenario file itself when it has a [transport] table (so the ECU applies the same model)."""
    from plant_emulator.scenario import load_scenario, scenarios_dir

    path = Path(scenario) if Path(scenario).suffix else scenarios_dir() / f"{scenario}.toml"
    return str(path) if load_scenario(scenario).transport is not None else None


def _check_inputs(args: argparse.Namespace) -> str:
    """One-line reason why the scenario or calibration cannot be used, or "" (before any process starts)."""
    from ecu import CalibrationError, load_calibration
    from plant_emulator.scenario import load_scenario

    try:
        load_scenario(args.scenario)
        if args.calibration:
            load_calibration(args.calibration)
    except (CalibrationError, ValueError, OSError) as exc:
        return " ".join(str(exc).split())
    return ""


def _scenario_duration(scenario: str) -> float:
    from plant_emulator.scenario import load_scenario

    return float(load_scenario(scenario).duration_s)


def main(argv: list[str] | None = None) -> int:
    # Ctrl-C must stop the run cleanly even when started from a shell that ignores SIGINT (background jobs)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    args = _parser().parse_args(argv)
    problem = _check_inputs(args)
    if problem:
        print(f"hil_run: {problem}", file=sys.stderr)
        return EXIT_USAGE
    run_dir = Path(args.out) if args.out else Path("runs") / time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"hil_run: cannot create run folder {run_dir}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    run_dir = run_dir.resolve()
    bus = f"udp:{args.port or free_udp_port()}"
    py = sys.executable
    common = ["--bus", bus, "--mode", args.mode]
    if args.rt_priority is not None:
        common += ["--rt-priority", str(args.rt_priority)]
    if args.mlock:
        common += ["--mlock"]
    transport = args.transport or _scenario_transport_file(args.scenario)
    if transport:
        common += ["--transport", str(Path(transport).resolve())]
    cpus = _cpus(args.cpus)
    # The ECU gets no --timeout: this script stops it when the plant is done, and a plant that is slow
    # to start (a JIT compilation on a loaded machine) must not make it give up.
    ecu_cmd = [py, "-m", "ecu.cli", "run", *common] + (["--cpu", str(cpus[1])] if cpus else [])
    if args.calibration:
        ecu_cmd += ["--calibration", str(Path(args.calibration).resolve())]
    scenario = str(Path(args.scenario).resolve()) if Path(args.scenario).suffix else args.scenario
    plant_cmd = [
        py,
        "-m",
        "plant_emulator.cli",
        "run",
        *common,
        "--timeout",
        f"{args.timeout:g}",
        "--scenario",
        scenario,
        "--clutch",
        args.clutch,
        "--log",
        str(run_dir / "bus.log"),
        "--report",
        str(run_dir),
    ] + (["--cpu", str(cpus[0])] if cpus else [])
    if args.duration:
        plant_cmd += ["--duration", f"{args.duration:g}"]
    write_runinfo(
        run_dir,
        RunInfo(
            node="bench",
            mode=args.mode,
            bus=bus,
            dbc=FileRef.of(str(DEFAULT_DBC)),
            scenario=FileRef.of(
                args.scenario,
                scenario
                if Path(scenario).suffix
                else REPO / "plant_emulator" / "data" / "scenarios" / f"{args.scenario}.toml",
            ),
            calibration=FileRef.of(
                args.calibration or "packaged", args.calibration or REPO / "ecu" / "data" / "calibration.toml"
            ),
            clutch=args.clutch,
            extra={
                "ecu_command": ecu_cmd,
                "plant_command": plant_cmd,
                "plant_params": FileRef.of(
                    "packaged", REPO / "plant_emulator" / "data" / "plant.toml"
                ).as_dict(),
            },
        ),
    )
    print(
        f"hil_run: {args.mode} on {bus} (udp_multicast, hop_limit=0), scenario {args.scenario}, "
        f"run folder {run_dir}"
    )
    cyclictest = None
    if args.mode == "realtime":
        from hilbus.runtime.host import Cyclictest

        cyclictest = Cyclictest(args.duration or _scenario_duration(args.scenario))
    ecu, ecu_pump, ecu_file = _start(ecu_cmd, run_dir / "ecu-console.txt", echo=False, prefix="")
    plant = plant_pump = plant_file = None
    interrupted = False
    try:
        plant, plant_pump, plant_file = _start(plant_cmd, run_dir / "plant-console.txt", echo=True, prefix="")
        while plant.poll() is None:
            if ecu.poll() is not None:  # the ECU died (e.g. a bad calibration): do not wait for the timeout
                _stop(plant)
                break
            time.sleep(0.1)
        plant_rc = plant.wait()
    except KeyboardInterrupt:
        interrupted = True
        plant_rc = _stop(plant) if plant is not None else 0
    finally:
        ecu_rc = _stop(ecu)
        for pump in (ecu_pump, plant_pump):
            if pump is not None:
                pump.join(timeout=5)
        for f in (ecu_file, plant_file):
            if f is not None:
                f.close()
    ecu_lines = (run_dir / "ecu-console.txt").read_text().strip().splitlines()
    ecu_last = ecu_lines[-1:]
    if args.mode == "realtime":
        print("ecu " + next((ln for ln in ecu_lines if ln.startswith("cycle ")), "lateness: not reported"))
        if cyclictest is not None:
            print(cyclictest.line())
    if interrupted:
        print(f"hil_run: stopped by Ctrl-C; logs complete in {run_dir}")
        return 0
    if plant_rc != 0 or ecu_rc not in (0, -signal.SIGINT):
        print(
            f"hil_run: failed (plant exit {plant_rc}, ecu exit {ecu_rc}: {' '.join(ecu_last)}); "
            f"see {run_dir}",
            file=sys.stderr,
        )
        return plant_rc or EXIT_USAGE
    print(f"hil_run: done; bus log {run_dir / 'bus.log'}, true states {run_dir / 'truth.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
