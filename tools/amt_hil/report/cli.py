"""``amt-report RUN_DIR``: (re)make a run folder's report (figures, report.md, kpi.json) from its files;
``amt-report --capture FILE [--out DIR] [--dbc FILE]``: the report of a CAN capture alone.

Also :func:`report_after_run`, which the run commands call at their end: a failed report is a one-line
warning, never a lost run (every other output is written before it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from hilbus.cli.common import make_parser
from hilbus.exit_codes import EXIT_FAILED, EXIT_USAGE

if TYPE_CHECKING:
    from amt_hil.report.build import ReportResult

PROG = "amt-report"


def _parser():
    p = make_parser(
        PROG,
        "Make the report of a run folder (per-shift figures as PNG, report.md, kpi.json), or with --capture "
        "that of a CAN capture alone (the same figures and KPIs as far as the bus carries them, and the "
        "capture's quality: CRC failures, counter gaps, missing cycles, period jitter).",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", nargs="?", help="a run folder (hil_run --out, closed_loop --out)")
    p.add_argument("--capture", metavar="FILE", help="a candump -L .log, .asc or .blf of the bench's bus")
    p.add_argument("--out", metavar="DIR", help="with --capture: the report folder (default: FILE's stem + -report)")
    p.add_argument("--dbc", metavar="FILE", help="with --capture: the DBC to decode with (default: the bench's)")
    return p


def _made(make: Callable[[], ReportResult], bad_input: type[Exception]) -> int:
    """Run ``make`` and say what it wrote; its bad-input error is one line and exit 2, no matplotlib exit 1."""
    try:
        result = make()
    except bad_input as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ImportError as exc:
        print(f"{PROG}: cannot plot: {exc}; install matplotlib (pip install 'amt-hil')", file=sys.stderr)
        return EXIT_FAILED
    print(f"{PROG}: {result.report} ({len(result.figures)} shift figures{', kiss point' if result.kiss else ''})")
    for note in result.notes:
        print(f"{PROG}: {note}")
    return 0


def _capture(args: argparse.Namespace) -> int:
    """``--capture FILE``: its report into --out (default beside the capture)."""
    from amt_hil.report.capture_read import CaptureError
    from hilbus.bus.codec import DEFAULT_DBC

    path = Path(args.capture)
    out = Path(args.out) if args.out else path.with_name(f"{path.stem}-report")
    dbc = Path(args.dbc) if args.dbc else DEFAULT_DBC

    def make() -> ReportResult:
        from amt_hil.report.capture_report import make_capture_report

        return make_capture_report(path, out, dbc)

    return _made(make, CaptureError)


def report_after_run(folder: Path, prog: str) -> Path | None:
    """The report of a run just finished; a failure is one line on stderr (the run's files stay as written)."""
    try:
        from amt_hil.report.build import make_report

        result = make_report(folder)
    except (Exception, KeyboardInterrupt) as exc:  # plotting must never lose a run: whatever failed, one line
        reason = "stopped by Ctrl-C" if isinstance(exc, KeyboardInterrupt) else " ".join(str(exc).split())
        reason = reason or type(exc).__name__
        print(f"{prog}: warning: no report ({reason}); remake it with `amt-report {folder}`", file=sys.stderr)
        return None
    return result.report


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``amt-report``: exit 0, 2 for a folder that is no run folder, 1 if plotting failed."""
    parser = _parser()
    args = parser.parse_args(argv)
    if (args.run_dir is None) == (args.capture is None):
        parser.error("give either RUN_DIR or --capture FILE")
    if args.capture is not None:
        return _capture(args)
    if args.out or args.dbc:
        parser.error("--out and --dbc go with --capture (a run folder's report is written into it)")
    from amt_hil.report.rundir import RunDirError

    def make() -> ReportResult:
        from amt_hil.report.build import make_report

        return make_report(args.run_dir)

    return _made(make, RunDirError)


if __name__ == "__main__":
    sys.exit(main())
