"""``ecu``: run the AMT controller as a bus node (``ecu run``) or check the host's buses (``ecu doctor``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ecu.calibration import CalibrationError
from ecu.controller import Ecu
from hilbus.cli import common, doctor
from hilbus.cli.common import UserError, fail
from hilbus.cli.runinfo import FileRef, RunInfo, write_runinfo

PROG = "ecu"


def _parser() -> argparse.ArgumentParser:
    p = common.make_parser(PROG, "AMT gearshift / dry-clutch controller ECU as a CAN bus node.")
    sub = p.add_subparsers(dest="command", required=True, metavar="{run,doctor}")
    run = sub.add_parser(
        "run",
        help="run the ECU on a bus until Ctrl-C (or --timeout / --duration)",
        description="Run the ECU node. Start the plant with the same --bus and --mode "
        "(plant-emulator run --bus ... --mode ...).",
    )
    common.add_run_arguments(run)
    run.add_argument(
        "--calibration",
        default=None,
        metavar="FILE",
        help="calibration TOML (default: the packaged ecu/data/calibration.toml)",
    )
    run.add_argument(
        "--duration",
        type=common.positive,
        default=None,
        metavar="S",
        help="realtime: stop after S seconds of wall time",
    )
    common.add_record_arguments(
        run,
        "ecu",
        "write ecu.csv (the ECU's internal signals every cycle, the columns and units of ecu/signal_columns.py; "
        "amt-report reads it from the plant's --report folder) and runinfo-ecu.json into DIR",
    )
    common.add_doctor_parser(sub)
    return p


def _create_ecu(calibration: str | None) -> Ecu:
    """The ECU with the calibration given (default: the packaged one); a bad file is the user's error."""
    if calibration is not None and not Path(calibration).is_file():
        raise UserError(
            f"calibration file {calibration} not found: pass an existing TOML file "
            f"or leave --calibration out for the packaged one"
        )
    try:
        return Ecu.create(calibration=calibration)
    except (CalibrationError, OSError, ValueError, KeyError, TypeError) as exc:
        reason = " ".join(str(exc).split())
        raise UserError(
            f"invalid calibration {calibration}: {reason}; fix the file or leave --calibration out"
        ) from None


def run(args: argparse.Namespace) -> int:
    """``ecu run``: validate inputs, open bus and log, run the node, print the summary."""
    # Imported here, for `run` only: the bus stack (python-can, cantools, the node runtime) more than doubles
    # the start-up time of `ecu --help`, `ecu doctor` and argument errors (measured 0.3 s -> 0.7 s).
    from ecu.node import EcuApp
    from ecu.signal_columns import EcuSignalRecorder
    from hilbus.cli.noderun import host_options, log_time_base, run_node, summary_lines, transport_spec

    codec = common.load_codec("ECU", args.dbc, args.secoc_key)
    ecu = _create_ecu(args.calibration)
    host_options(args)
    spec = transport_spec(args.transport)
    report_dir = common.report_folder(args)
    bus = common.open_bus(args, codec)
    log = recorder = None
    try:
        log = common.open_log(args.log, args.mode, args.dbc)
        info = RunInfo(
            node="ECU",
            mode=args.mode,
            bus=args.bus,
            dbc=FileRef.of(str(codec.dbc_path)),
            calibration=FileRef.of(args.calibration or "packaged", args.calibration or _packaged_calibration()),
            extra={
                "transport": spec.to_mapping() if spec is not None else None,
                "log_time_base": log_time_base(args.mode),
                "secoc_key_fingerprint": codec.key_fingerprint,
            },
        )
        for folder in {p for p in (report_dir, Path(args.log).parent if args.log else None) if p is not None}:
            write_runinfo(folder, info, name="runinfo-ecu.json")
        if report_dir is not None:
            recorder = EcuSignalRecorder(
                report_dir / "ecu.csv", args.mode == "realtime", mf4=report_dir / "ecu.mf4" if args.mf4 else None
            )
        app = EcuApp(ecu, bus_spec=args.bus, recorder=recorder)
        node = run_node(
            app, args, codec, bus, log, master=False, peer="plant", spec=spec, duration_s=args.duration,
            writers=(recorder,) if recorder is not None else (),
        )  # fmt: skip
    finally:
        if recorder is not None:
            recorder.close()
        if log is not None:
            log.close()
        bus.shutdown()
    for line in summary_lines(node, "ecu"):
        print(line)
    st = app.last_status
    if st is not None:
        print(
            f"ecu: {app.computed} control cycles, last phase {st.phase.name}, receive fault episodes "
            f"{st.fault_episodes}, cycles with inputs held {ecu.signals().get('held_cycles', 0)}"
        )
    code = common.finish(PROG, node.result)
    errors = [w.error for w in (log, recorder) if w is not None and w.error is not None]
    if errors:  # a refused write stopped the run: say so, exit non-zero
        return fail(PROG, errors[0])
    return code


def _packaged_calibration() -> str:
    return str(Path(__file__).resolve().parent / "data" / "calibration.toml")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ecu`` command."""
    args = _parser().parse_args(argv)
    if args.command == "doctor":
        return doctor.main()
    try:
        return run(args)
    except UserError as exc:
        return fail(PROG, str(exc))
    except BrokenPipeError:
        return common.stdout_gone(PROG)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
