"""The report of one run, from the files of its run folder (no plant, no ECU is run or imported).

:func:`make_report` reads truth.csv, events.csv, kpi.json (or kpi.csv), runinfo*.json and, for the ECU's
side, ecu.csv (an in-process run: every internal signal, every cycle) or the bus log's ECU_Status frames
(a bus run: phase, T̂_c and the kiss-point estimate at 10 ms, at the DBC's resolution); it writes the
figures in the manner of the paper's Figs. 7-10 as PNG and report.md into the same folder. ``amt-report
RUN_DIR`` remakes it (:mod:`amt_hil.report.cli`); a sweep can call :func:`make_report` on each run.
"""

from amt_hil.report.build import ReportResult, make_report
from amt_hil.report.rundir import RunData, RunDirError, load_run

__all__ = ["ReportResult", "RunData", "RunDirError", "load_run", "make_report"]
