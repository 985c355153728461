"""The bench's main job, no vcan needed: ECU and plant emulator as two processes on the host-local
udp bus (fresh port, hop_limit=0), the default five-upshift scenario in lockstep.

Prints the per-shift KPI table and writes a run folder (default ``runs/<UTC timestamp>/``):
``bus.log`` (candump -L format, every frame of both nodes, stamped with the simulated step time),
``truth.csv`` (the plant's true states per step on the same time base), ``events.csv``, ``kpi.csv`` /
``kpi.txt``/``kpi.json``, ``run.json``, ``runinfo.json`` (what reproduces the run), the two nodes' console
output, and the report (``report.md`` and a figure per shift, :mod:`amt_hil.report`; ``--no-report`` skips it).
Progress goes to stderr every 5 s. Ctrl-C stops both nodes cleanly; their logs are complete.

    amt-hil                                       # default scenario, lockstep (= python tools/hil_run.py)
    amt-hil --scenario launch_1_2 --out runs/quick

(``python -m amt_hil.hil_run`` is the same; the nodes are the installed ``ecu.cli`` and ``plant_emulator.cli``.)
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO

from amt_hil.progress import Progress
from amt_hil.report.cli import report_after_run
from ecu import CalibrationError, load_calibration
from ecu.calibration import DEFAULT_PATH as CALIBRATION
from hilbus.bus.codec import DEFAULT_DBC
from hilbus.bus.interface import free_udp_port
from hilbus.bus.secoc import KEY_ENV, load_key, new_key_hex
from hilbus.cli.common import make_parser, positive
from hilbus.cli.runinfo import FileRef, RunInfo, write_runinfo
from hilbus.exit_codes import EXIT_FAILED, EXIT_PEER, EXIT_USAGE
from hilbus.runtime.host import Cyclictest
from hilbus.runtime.record_mf4 import mf4_missing
from plant_emulator.param_file import default_params_path, load_params
from plant_emulator.param_overrides import add_set_option, apply_overrides, parse_set
from plant_emulator.scenario import load_scenario, scenarios_dir
from plant_emulator.sensors import add_sensors_option, load_sensor_set


def _parser() -> argparse.ArgumentParser:
    p = make_parser("hil_run", __doc__.split("\n\n")[0])
    p.add_argument(
        "--scenario",
        default="default",
        metavar="FILE|NAME",
        help="scenario name or TOML file (default: default, launch + four upshifts)",
    )
    p.add_argument("--clutch", choices=("new", "medium", "high"), default="new", help="clutch wear state")
    p.add_argument("--calibration", default=None, metavar="FILE", help="ECU calibration TOML")
    p.add_argument("--duration", type=positive, default=None, metavar="S", help="simulated seconds (default: scenario)")
    p.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="timing mode of both nodes (default: lockstep, deterministic and as fast as possible)",
    )
    add_set_option(p, "; passed to the plant")
    add_sensors_option(p, "; passed to the plant")
    p.add_argument("--out", default=None, metavar="DIR", help="run folder (default: runs/<UTC timestamp>)")
    p.add_argument(
        "--secoc-key",
        default=None,
        metavar="FILE",
        help="SecOC key file (32 hex digits) for both nodes (default: $AMT_SECOC_KEY, else a new key per run)",
    )
    p.add_argument("--port", type=int, default=None, help="udp port (default: a free one)")
    p.add_argument(
        "--no-report", action="store_true", help="skip the figures and report.md (amt-report DIR remakes them)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr while the nodes run")
    p.add_argument(
        "--mf4",
        action="store_true",
        help="also truth.mf4 and ecu.mf4 (ASAM MDF 4, SI units and comments, on the bus log's time base; the "
        "mf4 extra)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=20.0,
        metavar="S",
        help="the plant gives up when the ECU is silent this long (default 20)",
    )
    p.add_argument(
        "--transport",
        default=None,
        metavar="FILE",
        help="transport faults for both nodes: a TOML file with a [transport] table (default: the "
        "scenario's own [transport] table, if it has one)",
    )
    rt = p.add_argument_group("realtime host settings (passed to both nodes)")
    rt.add_argument(
        "--cpus",
        default="auto",
        metavar="P,E|auto|none",
        help="CPUs for the plant and the ECU (default auto: two different ones where at least four are "
        "available, else left to the scheduler; none: never pin)",
    )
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


def _pump(stream: IO[str], sinks: list[IO[str]], prefix: str = "") -> None:
    """Copy a child's output line by line to the sinks (our stdout and/or its console file)."""
    for line in iter(stream.readline, ""):
        for sink in sinks:
            sink.write(prefix + line if sink is sys.stdout and prefix else line)
            sink.flush()
    stream.close()


def _secoc_env(args: argparse.Namespace) -> dict[str, str]:
    """The SecOC key both nodes get, through their environment (never on a command line, which runinfo
    records): --secoc-key's file, else $AMT_SECOC_KEY, else a random key for this run only."""
    key = load_key(args.secoc_key) if args.secoc_key else None
    return {KEY_ENV: key.hex() if key is not None else os.environ.get(KEY_ENV) or new_key_hex()}


def _start(
    cmd: list[str], console: IO[str], echo: bool, prefix: str, env: Mapping[str, str]
) -> tuple[subprocess.Popen, threading.Thread]:
    """Start ``cmd`` with ``env`` added to ours, its output copied to ``console`` (and to our stdout with ``echo``)."""
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **env},
    )
    sinks = [console, sys.stdout] if echo else [console]
    t = threading.Thread(target=_pump, args=(proc.stdout, sinks, prefix), daemon=True)
    t.start()
    return proc, t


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
    path = Path(scenario) if Path(scenario).suffix else scenarios_dir() / f"{scenario}.toml"
    return str(path) if load_scenario(scenario).transport is not None else None


def _check_inputs(args: argparse.Namespace) -> str:
    """One-line reason why the scenario or calibration cannot be used, or "" (before any process starts)."""
    try:
        load_scenario(args.scenario)
        apply_overrides(load_params(), parse_set(args.overrides), "--set")
        if args.sensors:
            load_sensor_set(args.sensors)
        if args.calibration:
            load_calibration(args.calibration)
        if args.secoc_key:
            load_key(args.secoc_key)
    except (CalibrationError, ValueError, OSError) as exc:
        return " ".join(str(exc).split())
    return (mf4_missing() or "") if args.mf4 else ""


def _scenario_duration(scenario: str) -> float:
    return float(load_scenario(scenario).duration_s)


def _packaged_files(args: argparse.Namespace, scenario: str) -> tuple[FileRef, FileRef, FileRef]:
    """The run info's references to the scenario, the calibration and the plant parameters (the packaged
    files where no other was given), wherever the packages are installed."""
    scenario_file = scenario if Path(scenario).suffix else scenarios_dir() / f"{args.scenario}.toml"
    return (
        FileRef.of(args.scenario, scenario_file),
        FileRef.of(args.calibration or "packaged", args.calibration or CALIBRATION),
        FileRef.of("packaged", default_params_path()),
    )


def _node_commands(args: argparse.Namespace, run_dir: Path, bus: str) -> tuple[list[str], list[str]]:
    """The ``ecu run`` and ``plant-emulator run`` command lines (this Python, the installed packages)."""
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
    mf4 = ["--mf4"] if args.mf4 else []
    # the ECU's internal signals into the run folder (ecu.csv): the report plots its references from them
    ecu_cmd = [py, "-m", "ecu.cli", "run", *common, "--report", str(run_dir), *mf4]
    ecu_cmd += ["--cpu", str(cpus[1])] if cpus else []
    if args.calibration:
        ecu_cmd += ["--calibration", str(Path(args.calibration).resolve())]
    plant_cmd = [
        py,
        "-m",
        "plant_emulator.cli",
        "run",
        *common,
        "--timeout",
        f"{args.timeout:g}",
        "--scenario",
        _scenario_arg(args.scenario),
        "--clutch",
        args.clutch,
        "--log",
        str(run_dir / "bus.log"),
        "--report",
        str(run_dir),
        *mf4,
    ]
    plant_cmd += ["--cpu", str(cpus[0])] if cpus else []
    if args.duration:
        plant_cmd += ["--duration", f"{args.duration:g}"]
    for item in args.overrides:
        plant_cmd += ["--set", item]
    if args.sensors:
        plant_cmd += [
            "--sensors",
            str(Path(args.sensors).resolve()) if args.sensors.endswith(".toml") else args.sensors,
        ]
    return ecu_cmd, plant_cmd


def _scenario_arg(scenario: str) -> str:
    """A scenario file as an absolute path (the nodes may run elsewhere), a packaged name as it is."""
    return str(Path(scenario).resolve()) if Path(scenario).suffix else scenario


def _write_info(args: argparse.Namespace, run_dir: Path, bus: str, ecu_cmd: list[str], plant_cmd: list[str]) -> None:
    scenario_ref, calibration_ref, params_ref = _packaged_files(args, _scenario_arg(args.scenario))
    write_runinfo(
        run_dir,
        RunInfo(
            node="bench",
            mode=args.mode,
            bus=bus,
            dbc=FileRef.of(str(DEFAULT_DBC)),
            scenario=scenario_ref,
            calibration=calibration_ref,
            clutch=args.clutch,
            extra={"ecu_command": ecu_cmd, "plant_command": plant_cmd, "plant_params": params_ref.as_dict()},
        ),
    )


def _supervise(
    ecu_cmd: list[str], plant_cmd: list[str], run_dir: Path, progress: Progress | None, env: Mapping[str, str]
) -> tuple[int, int, bool]:
    """Run both nodes until the plant ends (or the ECU dies, or Ctrl-C): (plant exit, ECU exit, interrupted);
    ``progress`` is ticked meanwhile."""
    interrupted = False
    with open(run_dir / "ecu-console.txt", "w") as ecu_file, open(run_dir / "plant-console.txt", "w") as plant_file:
        ecu, ecu_pump = _start(ecu_cmd, ecu_file, echo=False, prefix="", env=env)
        plant = plant_pump = None
        try:
            plant, plant_pump = _start(plant_cmd, plant_file, echo=True, prefix="", env=env)
            while plant.poll() is None:
                if ecu.poll() is not None:  # the ECU died (e.g. a bad calibration): do not wait for the timeout
                    _stop(plant)
                    break
                if progress is not None:
                    progress.tick()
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
    return plant_rc, ecu_rc, interrupted


def node_failure(plant_rc: int, ecu_rc: int) -> int:
    """The job's exit code when a node failed: the plant's code, else the ECU's (2 bad input, 3 peer missing);
    a node killed by a signal or crashed is a runtime failure (1)."""
    for rc in (plant_rc, ecu_rc):
        if rc in (EXIT_USAGE, EXIT_PEER):
            return rc
    return EXIT_FAILED


def _run_dir(out: str | None) -> Path:
    """The run folder: ``out``, or runs/<UTC timestamp>."""
    return Path(out) if out else Path("runs") / time.strftime("%Y%m%d-%H%M%S", time.gmtime())


def main(argv: list[str] | None = None) -> int:
    """``python tools/hil_run.py``: start both nodes, wait for the plant, stop the ECU; exit 2 on bad input."""
    # Ctrl-C must stop the run cleanly even when started from a shell that ignores SIGINT (background jobs)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv[1:] if argv[:1] == ["run"] else argv)  # `amt-hil run ...` = `amt-hil ...`
    problem = _check_inputs(args)
    if problem:
        print(f"hil_run: {problem}", file=sys.stderr)
        return EXIT_USAGE
    run_dir = _run_dir(args.out)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"hil_run: cannot create run folder {run_dir}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    run_dir = run_dir.resolve()
    bus = f"udp:{args.port or free_udp_port()}"
    ecu_cmd, plant_cmd = _node_commands(args, run_dir, bus)
    _write_info(args, run_dir, bus, ecu_cmd, plant_cmd)
    print(f"hil_run: {args.mode} on {bus} (udp_multicast, hop_limit=0), scenario {args.scenario}, run folder {run_dir}")
    cyclictest = None
    if args.mode == "realtime":
        cyclictest = Cyclictest(args.duration or _scenario_duration(args.scenario))
    duration = args.duration or _scenario_duration(args.scenario)
    progress = None if args.quiet else Progress(run_dir / "truth.csv", duration)
    plant_rc, ecu_rc, interrupted = _supervise(ecu_cmd, plant_cmd, run_dir, progress, _secoc_env(args))
    if not args.no_report and (run_dir / "kpi.csv").is_file():
        report = report_after_run(run_dir, "hil_run")
        if report is not None:
            print(f"hil_run: report {report}")
    ecu_lines = (run_dir / "ecu-console.txt").read_text().strip().splitlines()
    if args.mode == "realtime":
        print("ecu " + next((ln for ln in ecu_lines if ln.startswith("cycle ")), "lateness: not reported"))
        if cyclictest is not None:
            print(cyclictest.line())
    if interrupted:
        print(f"hil_run: stopped by Ctrl-C; logs complete in {run_dir}")
        return 0
    if plant_rc == 1 and ecu_rc in (0, -signal.SIGINT):
        print(f"hil_run: the drive ended, but not every shift completed (kpi.txt says why); see {run_dir}")
        return EXIT_FAILED
    if plant_rc != 0 or ecu_rc not in (0, -signal.SIGINT):
        print(
            f"hil_run: failed (plant exit {plant_rc}, ecu exit {ecu_rc}: {' '.join(ecu_lines[-1:])}); see {run_dir}",
            file=sys.stderr,
        )
        return node_failure(plant_rc, ecu_rc)
    print(f"hil_run: done; bus log {run_dir / 'bus.log'}, true states {run_dir / 'truth.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
