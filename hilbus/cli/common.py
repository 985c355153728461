"""What the ``ecu`` and ``plant-emulator`` command lines share: bus/mode/log options, one-line errors,
clean stop on SIGINT/SIGTERM/SIGHUP, opening the codec, the bus and the log.

The command lines import this module before they parse their arguments, so it imports only the standard
library at the top: ``--help`` does not pay for cantools and python-can (about 0.3 s), nor ``doctor`` for
cantools. The openers import the bus package when they are called (these lazy imports are that, not hidden
structure).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    import can

    from hilbus.bus.codec import Codec
    from hilbus.bus.log import BusLog
    from hilbus.runtime.app import RunResult

from hilbus.exit_codes import EXIT_OK, EXIT_USAGE


class UserError(Exception):
    """A bad input or an unavailable resource: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``prog: error: ...`` plus the hint to use --help), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def version_text(prog: str) -> str:
    """``prog 0.1.0`` (the installed amt-hil's version; git commit when run from a checkout)."""
    from hilbus.cli.runinfo import git_commit, package_version

    commit = git_commit()
    return f"{prog} {package_version() or '(not installed)'}" + (f" (git {commit})" if commit else "")


class _Version(argparse.Action):
    """``--version``: print the version line and exit 0 (computed only when asked: git is a subprocess)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help="print the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(version_text(parser.prog))
        parser.exit(EXIT_OK)


def make_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """Top-level parser with the shared behaviour (one-line errors, ``--version``)."""
    p = _Parser(prog=prog, description=description)
    p.add_argument("--version", action=_Version)
    return p


def add_doctor_parser(sub: argparse._SubParsersAction) -> None:
    """The ``doctor`` subcommand both CLIs have."""
    sub.add_parser(
        "doctor",
        help="probe which CAN buses this host offers and how to get vcan",
        description="Probe AF_CAN, vcan0 and host-local udp multicast; say which --bus to use.",
    )


def bitrate(value: str) -> int:
    """argparse type: a CAN bitrate in bit/s (a positive integer)."""
    try:
        rate = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a bitrate in bit/s (e.g. 1000000)") from None
    if rate <= 0:
        raise argparse.ArgumentTypeError(f"{value!r}: a bitrate must be positive (e.g. 1000000)")
    return rate


def add_bus_options(p: argparse.ArgumentParser) -> None:
    """python-can's standard bus options, beside ``--bus``: the flags, names and meaning of
    ``can.cli.add_bus_arguments`` (``-i``, ``-c``, ``-b``, ``--bus-kwargs``), declared here rather than
    imported from it so that ``--help`` does not pay for importing python-can (0.3 s on a quick host)."""
    g = p.add_argument_group("python-can bus options (as python-can's can_logger/can_viewer take them)")
    g.add_argument(
        "-i", "--interface", default=None, metavar="INTERFACE",
        help="a python-can interface (pcan, kvaser, vector, ixxat, socketcan, ...); instead of --bus",
    )  # fmt: skip
    g.add_argument("-c", "--channel", default=None, metavar="CHANNEL", help="its channel (PCAN_USBBUS1, 0, can0)")
    g.add_argument(
        "-b", "--bitrate", type=bitrate, default=None, metavar="BITRATE",
        help="bit/s the adapter is opened at (default: the DBC's Baudrate, 1000000; not for virtual, udp, SocketCAN)",
    )  # fmt: skip
    g.add_argument(
        "--bus-kwargs", nargs="+", default=[], metavar="KEY=VALUE",
        help="more keyword arguments for the python-can bus, e.g. --bus-kwargs app_name=amt serial=1234",
    )  # fmt: skip


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """Options every ``run`` subcommand has."""
    p.add_argument(
        "--bus",
        default="",
        metavar="SPEC",
        help="vcan0/can0 (SocketCAN), udp or udp:PORT (host-local udp_multicast, hop_limit=0), "
        "virtual[:CH], IFACE:CHANNEL, or empty for python-can's config "
        "(CAN_INTERFACE/CAN_CHANNEL, ~/.canrc)",
    )
    add_bus_options(p)
    p.add_argument(
        "--mode",
        choices=("realtime", "lockstep"),
        default="realtime",
        help="realtime: own 1 ms cycle, latest values; lockstep: the plant is the time master "
        "(deterministic, as fast as possible). Both nodes must use the same mode",
    )
    p.add_argument("--dbc", default=None, metavar="FILE", help="bus contract (default: dbc/amt.dbc)")
    p.add_argument(
        "--secoc-key",
        default=None,
        metavar="FILE",
        help="SecOC key file, 32 hex digits (default: $AMT_SECOC_KEY); needed when the DBC authenticates commands",
    )
    p.add_argument(
        "--log",
        default=None,
        metavar="FILE",
        help="bus log, format by extension: .log (candump -L), .asc, .blf, .mf4 (needs the mf4 extra); run info "
        "is written beside it",
    )
    p.add_argument(
        "--timeout",
        type=positive,
        default=None,
        metavar="S",
        help="give up when the peer sent nothing valid for S seconds (exit 3 if it never appeared)",
    )
    p.add_argument(
        "--transport",
        default=None,
        metavar="FILE",
        help="deterministic transport faults on what this node receives: a TOML file with a [transport] table "
        "(seed, delay_cycles, [[transport.rule]] drops/bursts/late/duplicates per message)",
    )
    rt = p.add_argument_group("realtime host settings")
    rt.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help="run at SCHED_FIFO priority N (1..99; needs root or CAP_SYS_NICE)",
    )
    rt.add_argument("--cpu", type=int, default=None, metavar="N", help="pin the process to CPU N")
    rt.add_argument("--mlock", action="store_true", help="lock the process's memory (no page faults in the loop)")
    rt.add_argument(
        "--spin-us",
        type=float,
        default=0.0,
        metavar="US",
        help="busy-wait the last US microseconds before each deadline (only with a CPU of its own; "
        "never with --rt-priority; default 0: sleep)",
    )


def add_record_arguments(p: argparse.ArgumentParser, record: str, report_help: str) -> None:
    """``--report DIR`` (the node's files, ``record``.csv among them) and ``--mf4`` (its MF4 copy)."""
    p.add_argument("--report", default=None, metavar="DIR", help=report_help)
    p.add_argument(
        "--mf4",
        action="store_true",
        help=f"with --report: also {record}.mf4 beside {record}.csv (ASAM MDF 4, SI units and a comment per "
        "channel, on the bus log's time base; written from the CSV when the run ends; needs the mf4 extra)",
    )


def report_folder(args: argparse.Namespace) -> Path | None:
    """``--report DIR`` created (None without it); ``--mf4`` without it or without asammdf: UserError."""
    if args.mf4:
        from hilbus.runtime.record_mf4 import mf4_missing

        why = "--mf4 writes beside the --report DIR's CSV: give --report DIR" if args.report is None else mf4_missing()
        if why is not None:
            raise UserError(why)
    if args.report is None:
        return None
    folder = Path(args.report)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create report folder {folder}: {exc}") from None
    return folder


def positive(value: str) -> float:
    """argparse type: a positive, finite number of seconds (``inf`` and ``nan`` are refused too)."""
    try:
        x = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
    if not (x > 0 and math.isfinite(x)):
        raise argparse.ArgumentTypeError(f"{value!r} must be a finite number > 0")
    return x


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An Event set by SIGINT/SIGTERM/SIGHUP: the run loops poll it and finish at a step boundary, so the
    log, the true-state CSV and the report are complete. Handlers are restored after."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    wanted = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {s: signal.signal(s, handler) for s in wanted}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def load_codec(node: str, dbc: str | None, secoc_key: str | None = None) -> Codec:
    """The node's codec with its SecOC key (the file ``secoc_key``, else $AMT_SECOC_KEY); a bad DBC or key
    becomes a UserError."""
    from hilbus.bus.codec import Codec
    from hilbus.bus.dbc import DEFAULT_DBC, DbcError
    from hilbus.bus.secoc import SecOCKeyError, load_key

    try:
        key = load_key(secoc_key) if secoc_key is not None else None
        return Codec(node, dbc if dbc is not None else DEFAULT_DBC, key=key)
    except (DbcError, SecOCKeyError) as exc:
        raise UserError(str(exc)) from None


def open_bus(args: argparse.Namespace, codec: Codec) -> can.BusABC:
    """Open the bus of ``--bus`` or ``-i/-c``, with ``-b`` (else the DBC's bitrate) and ``--bus-kwargs``; an
    unavailable bus or a bad option becomes a UserError with the fix. ``args.bus`` is set to the spec the bus
    was opened from (``pcan:PCAN_USBBUS1`` for ``-i pcan -c PCAN_USBBUS1``): the run info and the peer
    hints name it."""
    from hilbus.bus.interface import BusUnavailable, options_spec, parse_bus_kwargs
    from hilbus.bus.interface import open_bus as _open

    try:
        args.bus = options_spec(args.bus, args.interface, args.channel)
        kwargs = parse_bus_kwargs(args.bus_kwargs)
        if args.bitrate is not None:
            kwargs["bitrate"] = args.bitrate
        return _open(args.bus, default_bitrate=codec.bitrate, **kwargs)
    except BusUnavailable as exc:
        raise UserError(str(exc)) from None


def open_log(path: str | None, mode: str = "realtime", dbc: str | None = None) -> BusLog | None:
    """The bus log writer for ``path`` (format by extension), or None; in lockstep an MF4 log's time base is
    the lockstep epoch (the frames' stamps count from it), ``dbc`` is attached to an MF4 log."""
    if path is None:
        return None
    from hilbus.bus.codec import DEFAULT_DBC
    from hilbus.bus.log import BusLog, LogError
    from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S

    try:
        start = LOCKSTEP_EPOCH_S if mode == "lockstep" else None
        return BusLog(path, start_s=start, dbc=Path(dbc) if dbc else DEFAULT_DBC)
    except LogError as exc:
        raise UserError(str(exc)) from None


def fail(prog: str, message: str) -> int:
    """Print a one-line error to stderr; return the usage exit code."""
    print(f"{prog}: {message}" if not message.startswith(prog) else message, file=sys.stderr)
    return EXIT_USAGE


def stdout_gone(prog: str) -> int:
    """stdout was closed under the run (``| head``: BrokenPipeError): point it at /dev/null so nothing else
    fails on it (the interpreter's final flush included), say so on stderr, and return the usage exit code.
    The files the run had open are closed by then (the commands close them in ``finally``)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return fail(prog, "stdout was closed (broken pipe): the run was stopped there; its files are closed")


def finish(prog: str, result: RunResult) -> int:
    """A node run's outcome: its reason on stdout and exit 0, or a one-line error and the run's exit code
    (``hilbus.exit_codes``: 2 a peer on another DBC, 3 the peer missing, silent or restarted)."""
    if result.exit_code != EXIT_OK:
        fail(prog, result.reason)
        return result.exit_code
    print(result.reason)
    return EXIT_OK
