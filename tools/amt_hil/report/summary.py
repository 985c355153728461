"""report.md: the one-page summary of a run (KPI table with units, the run's settings, the figures, the
shifts that did not complete and why, what the run's files could not show)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from amt_hil.report.rundir import RunData
from plant_emulator.shift_kpi import PAPER_TABLE_I

RPM_PER_RAD_S = 30.0 / math.pi

#: (header, KPI field, unit shown, scale from the field's SI unit, format)
COLUMNS: tuple[tuple[str, str, str, float, str], ...] = (
    ("E_d", "E_d", "J", 1.0, "{:.0f}"),
    ("Δt gear in → lock-up", "dt_gear_in", "s", 1.0, "{:.3f}"),
    ("shift t (request → lock-up)", "dt_shift", "s", 1.0, "{:.3f}"),
    ("from T_c → lock-up", "dt_engagement", "s", 1.0, "{:.3f}"),
    ("\\|dω_sl/dt(t̄⁻)\\|", "slip_accel_lockup", "rad/s²", 1.0, "{:.1f}"),
    ("min ω_e", "omega_e_min", "rpm", RPM_PER_RAD_S, "{:.0f}"),
    ("jerk peak", "jerk_peak", "m/s³", 1.0, "{:.2f}"),
    ("t̄ lock-up", "t_lockup", "s", 1.0, "{:.3f}"),
    ("rollback", "rollback_m", "m", 1.0, "{:.3f}"),
)


def _num(value: Any, scale: float, fmt: str) -> str:
    if isinstance(value, (int, float)) and math.isfinite(value):
        return fmt.format(value * scale)
    return "–"


def kpi_table(kpis: list[dict[str, Any]], stall: bool = True) -> list[str]:
    """The KPI rows as a Markdown table, the paper's Table I beside (E_d, Δt, |dω_sl/dt|); ``stall=False``
    leaves out the stall column (a capture does not carry the plant's STALL event)."""
    head = ["shift", "status", *(f"{h} [{u}]" for h, _, u, _, _ in COLUMNS), *(["stall"] if stall else [])]
    head += ["paper E_d [J]", "paper Δt [s]", "paper \\|dω_sl/dt\\| [rad/s²]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k in kpis:
        paper = PAPER_TABLE_I.get(str(k["name"]), (math.nan, math.nan, math.nan))
        cells = [str(k["name"]), str(k.get("status", ""))]
        cells += [_num(k.get(f), s, fmt) for _, f, _, s, fmt in COLUMNS]
        cells += ["yes" if k.get("stall") else "no"] if stall else []
        cells += [_num(paper[0], 1.0, "{:.0f}"), _num(paper[1], 1.0, "{:.2f}"), _num(paper[2], 1.0, "{:.1f}")]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _ref(doc: Any) -> str:
    if not isinstance(doc, dict):
        return "–"
    sha = (doc.get("sha256") or "")[:12]
    return f"{doc.get('spec')} (`{doc.get('path')}`{', sha256 ' + sha if sha else ''})"


def settings(info: dict[str, Any]) -> list[str]:
    """The run's settings from its run info, one bullet each."""
    extra = info.get("extra", {})
    base = extra.get("log_time_base") or {}
    items = [
        ("mode", info.get("mode")),
        ("bus", info.get("bus")),
        ("scenario", _ref(info.get("scenario"))),
        ("clutch", info.get("clutch")),
        ("calibration", _ref(info.get("calibration"))),
        ("DBC", _ref(info.get("dbc"))),
        ("duration", f"{extra['duration_s']:g} s" if "duration_s" in extra else "the scenario's"),
        ("plant overrides", extra.get("plant_overrides") or "none"),
        ("log time base", base.get("rule", "–") + (f" (epoch {base['epoch_utc']})" if "epoch_utc" in base else "")),
        ("version", f"{info.get('package_version')}, git {info.get('git_commit')}"),
        ("written", info.get("written_utc")),
    ]
    return [f"- **{k}**: {v}" for k, v in items]


def write_markdown(
    run: RunData, figures: list[tuple[str, Path]], kiss: Path | None, notes: list[str], path: Path
) -> None:
    """Write report.md: title, settings, KPI table, unfinished shifts, figures, what is missing."""
    lines = [f"# Run report: {run.folder.name}", "", "## Settings", "", *settings(run.info), ""]
    lines += ["## KPIs per shift (from the plant's true states; paper Table I beside)", ""]
    lines += [*kpi_table(run.kpis), ""]
    bad = [k for k in run.kpis if k.get("status", "complete") != "complete"]
    lines += ["## Unfinished shifts", ""]
    lines += [f"- {k['name']}: {k['status']}" for k in bad] or ["none: every planned shift completed"]
    lines += ["", "## Figures", ""]
    lines += [f"- shift {name}: [{p.name}]({p.name})" for name, p in figures]
    if kiss is not None:
        lines.append(f"- kiss-point estimate over the engagements: [{kiss.name}]({kiss.name})")
    lines += ["", f"ECU signals from: {run.ecu_source or 'nowhere (none recorded)'}", ""]
    if run.missing or notes:
        lines += ["## Not plotted", "", *(f"- {m}" for m in [*run.missing, *notes]), ""]
    path.write_text("\n".join(lines))
