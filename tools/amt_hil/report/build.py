"""Make the report of one run folder: kpi.json (when the run wrote only kpi.csv), the figures, report.md."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from amt_hil.report.figures import kiss_figure, shift_figure
from amt_hil.report.rundir import RunData, load_run, shift_spans
from amt_hil.report.summary import write_markdown

REPORT_NAME = "report.md"
KISS_FIGURE = "kiss_point.png"


@dataclass(frozen=True)
class ReportResult:
    """What was written: report.md, each shift's figure, the kiss-point figure (None if no estimate)."""

    report: Path
    figures: list[tuple[str, Path]]
    kiss: Path | None
    notes: list[str]


def figure_name(shift: str) -> str:
    """``N-1`` -> ``shift_N-1.png``."""
    return f"shift_{shift}.png"


def _kpi_json(run: RunData) -> None:
    """kpi.json from kpi.csv for a run that wrote only the CSV (an older plant); the plant writes it itself."""
    path = run.folder / "kpi.json"
    if not path.is_file():
        rows = [
            {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()} for r in run.kpis
        ]
        path.write_text(json.dumps({"units": run.units, "shifts": rows}, indent=1) + "\n")


def draw_figures(run: RunData) -> tuple[list[tuple[str, Path]], Path | None, list[str]]:
    """Each requested shift's figure and the kiss-point figure into the run's folder; what was not drawn.
    Shared by the run-folder report and the capture report (:mod:`amt_hil.report.capture_report`)."""
    figures: list[tuple[str, Path]] = []
    notes: list[str] = []
    t_end = float(run.truth["t_s"][-1])
    for kpi, span in zip(run.kpis, shift_spans(run.kpis, t_end), strict=True):
        if span is None:
            notes.append(f"shift {kpi['name']}: no figure, it was never requested ({kpi.get('status', '')})")
            continue
        path = run.folder / figure_name(str(kpi["name"]))
        shift_figure(run, kpi, span, path)
        figures.append((str(kpi["name"]), path))
    kiss: Path | None = run.folder / KISS_FIGURE
    if not kiss_figure(run, run.folder / KISS_FIGURE):
        kiss = None
        notes.append("kiss-point estimate: the run holds no ECU estimate")
    return figures, kiss, notes


def make_report(folder: str | Path) -> ReportResult:
    """Read the run folder and write its report into it; RunDirError when it is no run folder."""
    run = load_run(folder)
    _kpi_json(run)
    figures, kiss, notes = draw_figures(run)
    report = run.folder / REPORT_NAME
    write_markdown(run, figures, kiss, notes, report)
    return ReportResult(report, figures, kiss, notes)
