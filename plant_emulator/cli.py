"""``plant-emulator``: run the car as a bus node (``run``), the open-loop demo (``demo``), or ``doctor``."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hilbus.cli import common
from hilbus.cli.common import UserError, fail
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.exit_codes import EXIT_FAILED
from plant_emulator.param_file import default_params_path
from plant_emulator.param_overrides import add_set_option
from plant_emulator.sensors import add_sensors_option

# The plant, the node runtime and the demo are imported inside the commands that use them, on purpose:
# they bring in Numba and the bus stack, which ``--help`` and a mistyped argument should not wait for.

if TYPE_CHECKING:
    from plant_emulator.plant import Plant

PROG = "plant-emulator"
EXIT_UNFINISHED = EXIT_FAILED  #: the run ended normally, but a shift did not complete (the KPI table says why)


def _parser():
    p = common.make_parser(
        PROG,
        "AMT plant emulator (engine, dry clutch, actuator, driveline, vehicle, "
        "driver) as a CAN bus node; the lockstep time master.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="{run,demo,doctor}")
    run = sub.add_parser(
        "run",
        help="run a scenario against an ECU on the bus",
        description="Run the plant node. Start the ECU with the same --bus and --mode (ecu run --bus ... --mode ...).",
    )
    common.add_run_arguments(run)
    run.add_argument(
        "--scenario",
        default="default",
        metavar="FILE|NAME",
        help="scenario TOML file or packaged name (default: default, five upshifts)",
    )
    run.add_argument(
        "--clutch", choices=("new", "medium", "high"), default="new", help="clutch wear state (default: new)"
    )
    run.add_argument(
        "--duration",
        type=common.positive,
        default=None,
        metavar="S",
        help="simulated seconds to run (default: the scenario's own length)",
    )
    add_set_option(run)
    add_sensors_option(run)
    run.add_argument(
        "--catch-up",
        action="store_true",
        help="realtime: after an overrun of the plant's own, step the missed cycles with the same commands "
        "(simulated time stays with the wall clock; default: advance one cycle, simulated time falls behind)",
    )
    common.add_record_arguments(
        run,
        "truth",
        "write truth.csv (true states on the bus time base), events.csv, kpi.csv/kpi.json/kpi.txt, run.json and "
        "runinfo into DIR",
    )
    sub.add_parser(  # its options are plant_emulator.demo's own: main() hands them over
        "demo",
        help="open-loop plant demo (no ECU, no bus): [--scenario NAME] [--clutch WEAR] [--duration S] [--set K=V]",
        add_help=False,
    )
    common.add_doctor_parser(sub)
    return p


def _create_plant(
    scenario: str, clutch: str, overrides: list[str] | None = None, sensors: str | None = None
) -> tuple[Plant, Path]:
    """The plant for ``scenario`` (name or TOML path) with the ``--set KEY=VALUE`` ``overrides``, and the
    scenario file used; bad input -> UserError."""
    from plant_emulator import Plant
    from plant_emulator.param_overrides import parse_set
    from plant_emulator.scenario import scenarios_dir

    try:
        plant = Plant.create(clutch=clutch, scenario=scenario, overrides=parse_set(overrides or []), sensors=sensors)
    except (ValueError, OSError) as exc:
        raise UserError(" ".join(str(exc).split())) from None
    path = Path(scenario) if Path(scenario).suffix else scenarios_dir() / f"{scenario}.toml"
    return plant, path


def run(args: argparse.Namespace) -> int:
    """``plant-emulator run``: validate inputs, open bus, log and report, run, print KPIs."""
    from hilbus.cli.noderun import host_options, log_time_base, run_node, summary_lines, transport_spec
    from hilbus.cli.runinfo import FileRef, RunInfo, write_runinfo
    from plant_emulator.kpi import planned_shifts, rollback_radius, unfinished, unfinished_line
    from plant_emulator.node import (
        PlantApp,
        TruthRecorder,
        ecu_seen,
        shift_kpis,
    )

    codec = common.load_codec("PLANT", args.dbc, args.secoc_key)
    plant, scenario_file = _create_plant(args.scenario, args.clutch, args.overrides, args.sensors)
    duration = args.duration if args.duration is not None else plant.scenario.duration_s
    n_steps = round(duration / BASE_PERIOD_S)
    host_options(args)
    spec = transport_spec(args.transport, plant.scenario.transport)
    report_dir = common.report_folder(args)
    bus = common.open_bus(args, codec)
    log = recorder = None
    try:
        log = common.open_log(args.log, args.mode, args.dbc)
        info = RunInfo(
            node="PLANT",
            mode=args.mode,
            bus=args.bus,
            dbc=FileRef.of(str(codec.dbc_path)),
            scenario=FileRef.of(args.scenario, scenario_file),
            clutch=args.clutch,
            seed=spec.seed if spec is not None else None,
            extra={
                "duration_s": duration,
                "steps": n_steps,
                "seed_note": "the plant and driver have no random inputs; the seed is the transport model's",
                "transport": spec.to_mapping() if spec is not None else None,
                "plant_params": FileRef.of("packaged", default_params_path()).as_dict(),
                "plant_overrides": plant.overrides,  # the scenario's [plant] table, then --set (later wins)
                "sensors": plant.sensor_spec.describe(),
                "clutch_kiss_m": float(plant.params.clutch.curve(args.clutch).x_kiss_m),  # the true kiss point
                "log_time_base": log_time_base(args.mode),
                "secoc_key_fingerprint": codec.key_fingerprint,  # a hash of its hash: never the key
            },
        )
        for folder in {p for p in (report_dir, Path(args.log).parent if args.log else None) if p is not None}:
            write_runinfo(folder, info, name="runinfo-plant.json")
        recorder = TruthRecorder(  # streams rows to truth.csv; keeps none in memory (realtime runs are unbounded)
            report_dir / "truth.csv" if report_dir else None,
            realtime=args.mode == "realtime",
            keep_rows=False,
            mf4=report_dir / "truth.mf4" if report_dir and args.mf4 else None,
        )
        app = PlantApp(
            plant,
            recorder,
            n_steps,
            command_loss_s=plant.params.watchdog.command_loss_s,
            bus_spec=args.bus,
            realtime=args.mode == "realtime",
            planned=planned_shifts(plant.scenario),
            wheel_radius_m=rollback_radius(plant.params, plant.scenario),
            catch_up=args.catch_up,
        )
        node = run_node(app, args, codec, bus, log, master=True, peer="ECU", spec=spec, writers=(recorder,))
    finally:
        if recorder is not None:
            recorder.close()
        if log is not None:
            log.close()
        bus.shutdown()
    for line in summary_lines(node, "plant"):
        print(line)
    if app.skipped:
        print(
            f"plant: {app.skipped} base cycles left out after its own overruns: simulated time "
            f"{app.steps * BASE_PERIOD_S:.3f} s is {app.skipped * BASE_PERIOD_S:.3f} s behind the wall clock "
            "(--catch-up keeps up)"
        )
    seen = ecu_seen(node.supervisor)
    if seen["status_received"]:
        print(
            f"ECU as it reported itself at the end: phase {seen['phase']}, receive fault episodes "
            f"{seen['fault_episodes']}, fault bits {seen['faults']:#x}"
        )
    errors = [w.error for w in (log, recorder) if w is not None and w.error is not None]
    _report(app, node, report_dir, seen, errors)
    code = common.finish(PROG, node.result)
    if errors:  # a refused write (disk full, folder gone) stopped the run or lost its report: exit non-zero
        return fail(PROG, errors[0])
    whole = app.steps * BASE_PERIOD_S >= plant.scenario.duration_s - 0.5 * BASE_PERIOD_S  # ran the whole drive
    bad = unfinished(shift_kpis(app)) if whole else []
    if code == 0 and bad:
        print(f"{PROG}: {len(bad)} shift(s) did not complete: {unfinished_line(bad)}", file=sys.stderr)
        return EXIT_UNFINISHED
    return code


def _report(app: Any, node: Any, report_dir: Path | None, seen: dict[str, Any], errors: list[str]) -> None:
    """Print the KPI table and write the report files and run.json (refused writes added to ``errors``)."""
    from plant_emulator.node import e2e_summary

    table = _write_report(app, report_dir, errors)
    if table:
        print(table)
    if report_dir is not None:
        r = node.result
        _write_summary(
            app,
            report_dir,
            errors,
            {
                "exit_code": r.exit_code,
                "reason": r.reason,
                "mode": r.mode,
                "cycles": r.steps,
                "wall_s": r.wall_s,
                "clock": dict(r.clock) if r.clock is not None else None,
                "protocol": r.protocol,
                "ecu": seen,
                "plant_cycles_skipped": app.skipped,
                "watchdog_events": dict(Counter(e.kind for e in app.watchdog.events)),
                "host": node.host_lines,
                "e2e": e2e_summary(node.supervisor),
                "rx": {
                    n: {"received": c.received, "timeouts": c.timeouts, "longest_gap_s": c.longest_gap_s}
                    for n, c in node.supervisor.counts.items()
                },
            },
        )


def _write_report(app: Any, folder: Path | None, errors: list[str]) -> str:
    """The KPI table, written with the events into ``folder``; a refused write is added to ``errors`` and the
    table still returned (printed), not written."""
    from plant_emulator.node import write_report

    try:
        return write_report(app, folder)
    except OSError as exc:
        errors.append(f"cannot write the report in {folder}: {exc.strerror or exc} (folder removed or disk full)")
        return write_report(app, None)


def _write_summary(app: Any, folder: Path, errors: list[str], run: dict[str, Any]) -> None:
    """run.json; a refused write is added to ``errors``."""
    from plant_emulator.node import write_summary

    try:
        write_summary(app, folder, run)
    except OSError as exc:
        errors.append(f"cannot write {folder / 'run.json'}: {exc.strerror or exc} (folder removed or disk full)")


def demo(argv: list[str]) -> int:
    """``plant-emulator demo [options]``: the plant alone, driven open loop (no ECU, no bus), with the options
    of ``python -m plant_emulator.demo``."""
    from plant_emulator import demo as open_loop

    return open_loop.main(argv, prog=f"{PROG} demo")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``plant-emulator`` command."""
    parser = _parser()
    args, rest = parser.parse_known_args(argv)
    if args.command == "demo":
        return demo(rest)
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    if args.command == "doctor":
        from hilbus.cli import doctor

        return doctor.main()
    try:
        return run(args)
    except UserError as exc:
        return fail(PROG, str(exc))
    except BrokenPipeError:
        return common.stdout_gone(PROG)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
