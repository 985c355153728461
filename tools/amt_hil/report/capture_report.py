"""The report of a capture alone (``amt-report --capture FILE``): the signals rebuilt from the bus, the same
per-shift figures as a run's report (:func:`amt_hil.report.build.draw_figures`), the KPI table as far as the
bus carries it (:mod:`amt_hil.report.capture_kpi`) and what is wrong in the capture
(:mod:`amt_hil.report.capture_quality`), written as report.md, kpi.json and quality.csv into one folder."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from amt_hil.report.build import REPORT_NAME, ReportResult, draw_figures
from amt_hil.report.capture_kpi import KPI_SOURCES, capture_kpis
from amt_hil.report.capture_quality import MessageQuality
from amt_hil.report.capture_read import Capture, read_capture
from amt_hil.report.rundir import RunData
from amt_hil.report.summary import kpi_table
from hilbus.bus.dbc import load_dbc
from hilbus.contract.mapping import RPM_PER_RAD_S
from hilbus.contract.messages import SPEEDS
from plant_emulator.node import kpi_json_rows, kpi_row
from plant_emulator.shift_kpi import KPI_UNITS

QUALITY_NAME = "quality.csv"
NOT_ON_BUS = (
    "T_c (true clutch torque): not on the bus; the torque panel shows the ECU's estimate T̂_c (ECU_Status)",
    "vehicle acceleration (the lurch): not on the bus (the plant's true acceleration and wheel radius)",
    "ω_e, ω_c and x_c references: the ECU keeps them in its process (not on the bus)",
)


def slip_resolution(dbc: Path) -> float:
    """One resolution step of the measured slip ω_e - ω_c [rad/s]: half a step of each speed signal."""
    msg = load_dbc(dbc).get_message_by_name(SPEEDS)
    steps = [msg.get_signal_by_name(n).scale for n in ("EngineSpeed", "ClutchSpeed")]
    return 0.5 * sum(steps) / RPM_PER_RAD_S


def gear_events(s: dict[str, np.ndarray]) -> list[tuple[float, str, str]]:
    """GEAR_OUT / GEAR_IN where ``GearEngaged`` changes (to 0: out; to a gear: in), for the figures' marks."""
    g = s["gear"]
    idx = np.flatnonzero(np.diff(g)) + 1
    return [(float(s["t_s"][i]), "GEAR_IN" if g[i] else "GEAR_OUT", f"gear={int(g[i])}") for i in idx]


def run_data(cap: Capture, out: Path, dbc: Path, rows: list[dict[str, Any]]) -> RunData:
    """The capture as the report's RunData: the bus samples for the truth, ECU_Status for the ECU's side."""
    s = cap.samples
    truth = {**s, "omega_sl": s["omega_e"] - s["omega_c"]}
    extra = {"log_time_base": {"rule": cap.time_base}}
    info: dict[str, Any] = {"dbc": {"spec": "capture", "path": str(dbc)}, "bus": f"capture {cap.path}", "extra": extra}
    source = f"{cap.path.name}: ECU_Status frames (every 10 ms, at the DBC's resolution)"
    return RunData(out, truth, cap.status, source, rows, dict(KPI_UNITS), gear_events(s), info, list(NOT_ON_BUS))


def _cell(v: float) -> str:
    return f"{v * 1e3:.3f}" if math.isfinite(v) else "–"


def quality_table(rows: list[MessageQuality], unknown: dict[int, int]) -> list[str]:
    """The capture-quality section as Markdown lines."""
    head = "| message | period [ms] | frames | CRC fail | length fail | range fail | counter lost | repeats | "
    head += "jumps | missing cycles | jitter p50 [ms] | p99 [ms] | max [ms] |"
    lines = [head, "|" + "---|" * 13]
    for q in rows:
        cells = [q.name, _cell(q.period_s), q.frames, q.crc, q.length, q.range, q.counter_lost, q.repeats, q.jumps]
        cells += [q.missing_cycles, _cell(q.jitter_p50_s), _cell(q.jitter_p99_s), _cell(q.jitter_max_s)]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    if unknown:
        lines += [
            "",
            "Ids the DBC does not declare: " + ", ".join(f"0x{i:03X} ×{n}" for i, n in sorted(unknown.items())),
        ]
    return lines


def write_quality_csv(rows: list[MessageQuality], path: Path) -> None:
    """quality.csv: the capture-quality figures per message, times in s."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(asdict(rows[0])))
        w.writeheader()
        w.writerows(asdict(q) for q in rows)


def _markdown(run: RunData, cap: Capture, figures: list[tuple[str, Path]], kiss: Path | None, notes: list[str]) -> str:
    rows = cap.quality.rows()
    lines = [
        f"# Capture report: {cap.path.name}",
        "",
        f"- **capture**: `{cap.path}`",
        f"- **time base**: {cap.time_base}",
    ]
    lines += [f"- **DBC**: `{run.info['dbc']['path']}`", ""]
    lines += ["## KPIs per shift (from the bus signals; see below which are estimates)", ""]
    lines += [*kpi_table(run.kpis, stall=False), ""]
    lines += ["How each KPI is obtained from the bus:", "", *(f"- `{k}`: {v}" for k, v in KPI_SOURCES.items()), ""]
    lines += ["## Capture quality", "", *quality_table(rows, dict(cap.quality.unknown_ids)), ""]
    lines += ["## Figures", "", *(f"- shift {n}: [{p.name}]({p.name})" for n, p in figures)]
    if kiss is not None:
        lines.append(f"- kiss-point estimate over the engagements: [{kiss.name}]({kiss.name})")
    lines += ["", "## Not plotted", "", *(f"- {m}" for m in [*run.missing, *notes]), ""]
    return "\n".join(lines)


def make_capture_report(capture: str | Path, out: str | Path, dbc: Path) -> ReportResult:
    """Decode ``capture`` and write its report into ``out`` (created); CaptureError when it is unreadable."""
    cap = read_capture(capture, dbc)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kpis = capture_kpis(cap.samples, cap.status, slip_resolution(dbc))
    run = run_data(cap, out, dbc, [kpi_row(k) for k in kpis])
    doc = {"units": KPI_UNITS, "sources": KPI_SOURCES, "shifts": kpi_json_rows(kpis)}
    (out / "kpi.json").write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    write_quality_csv(cap.quality.rows(), out / QUALITY_NAME)
    figures, kiss, notes = draw_figures(run)
    report = out / REPORT_NAME
    report.write_text(_markdown(run, cap, figures, kiss, notes))
    return ReportResult(report, figures, kiss, notes)
