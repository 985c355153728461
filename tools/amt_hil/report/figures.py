"""The run's figures in the manner of the paper's Figs. 7-10, as PNG (matplotlib, Agg, no pyplot state).

Per shift: ω_e and ω_c with their references where the run has them, the ECU phases shaded; T_e, T̂_c
and T_c; x_c and x_c^ref; the slip, and around lock-up the slip with the vehicle acceleration (the
lurch). Over the run: the kiss-point estimate after each engagement against the true kiss point.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from amt_hil.report.rundir import RunData, phase_name
from hilbus.contract.signals import Phase

RPM_PER_RAD_S = 30.0 / math.pi
MM_PER_M = 1e3
LOCKUP_ZOOM_S = (0.15, 0.35)  #: the lock-up panel: before, after t̄ [s]
DPI = 100
KISS_MARGIN_MM = 0.5  #: the kiss figure shows at least this much either side of the estimates [mm]
#: the phases whose law computes a reference; elsewhere the ECU only holds its last value (ecu/phase_laws.py)
ACTIVE_PHASES = {
    "omega_c_ref": {int(Phase.SLIPPING_CLOSING), int(Phase.SYNCHRONIZATION), int(Phase.GO_TO_SLIPPING)},
}
PHASE_COLOURS = {0: "#dddddd", 1: "#a6cee3", 2: "#b2df8a", 3: "#fdbf6f", 4: "#cab2d6", 5: "#ffff99", 7: "#fb9a99"}


def _sel(t: np.ndarray, span: tuple[float, float]) -> np.ndarray:
    return (t >= span[0]) & (t <= span[1])


def _shade_phases(axes: list[Any], run: RunData, span: tuple[float, float]) -> list[tuple[str, str]]:
    """Shade each ECU phase over the span on every axis; returns the (name, colour) shown."""
    if "phase" not in run.ecu:
        return []
    t, ph = run.ecu["t_s"], run.ecu["phase"]
    m = _sel(t, span)
    t, ph = t[m], ph[m]
    shown: dict[str, str] = {}
    if not len(t):
        return []
    change = np.flatnonzero(np.diff(ph)) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [len(t) - 1]))
    for a, b in zip(starts, ends, strict=True):
        colour = PHASE_COLOURS.get(round(ph[a]), "#ffffff")
        shown[phase_name(ph[a])] = colour
        for ax in axes:
            ax.axvspan(t[a], t[b], color=colour, alpha=0.45, lw=0)
    return list(shown.items())


def _marks(axes: list[Any], run: RunData, span: tuple[float, float], kpi: dict[str, Any]) -> None:
    for t, kind, _ in run.events:
        if span[0] <= t <= span[1] and kind in ("GEAR_OUT", "GEAR_IN"):
            for ax in axes:
                ax.axvline(t, color="grey", ls=":", lw=0.8)
    if math.isfinite(kpi["t_lockup"]):
        for ax in axes:
            ax.axvline(kpi["t_lockup"], color="k", ls="--", lw=0.8)


def _plot(ax: Any, data: dict[str, np.ndarray], key: str, span: tuple[float, float], scale: float, **kw: Any) -> bool:
    if key not in data:
        return False
    m = _sel(data["t_s"], span)
    y = data[key][m] * scale
    if key in ACTIVE_PHASES and "phase" in data:  # a held reference the law does not use is left out (gaps)
        y = np.where(np.isin(np.round(data["phase"][m]), list(ACTIVE_PHASES[key])), y, np.nan)
    ax.plot(data["t_s"][m], y, **kw)
    return True


def _lockup_panel(ax: Any, run: RunData, kpi: dict[str, Any]) -> None:
    tl = kpi["t_lockup"]
    if not math.isfinite(tl):
        ax.text(0.5, 0.5, f"no lock-up: {kpi.get('status', '')}", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return
    span = (tl - LOCKUP_ZOOM_S[0], tl + LOCKUP_ZOOM_S[1])
    _plot(ax, run.truth, "omega_sl", span, 1.0, color="C3", label="ω_sl")
    ax.axvline(tl, color="k", ls="--", lw=0.8)
    ax.set_ylabel("slip ω_sl [rad/s]")
    ax.set_xlabel(f"t [s] (lock-up t̄ = {tl:.3f} s, |dω_sl/dt(t̄⁻)| = {kpi['slip_accel_lockup']:.1f} rad/s²)")
    if "vehicle_accel" not in run.truth:  # a capture: the bus does not carry the vehicle's acceleration
        ax.set_title("around lock-up: slip (the vehicle acceleration is not in this data)", fontsize=9)
        return
    acc = ax.twinx()
    _plot(acc, run.truth, "vehicle_accel", span, 1.0, color="C4", label="vehicle acceleration")
    acc.set_ylabel("vehicle accel. [m/s²]", color="C4")
    ax.set_title(f"around lock-up: slip and lurch (jerk peak {kpi['jerk_peak']:.2f} m/s³)", fontsize=9)


def shift_figure(run: RunData, kpi: dict[str, Any], span: tuple[float, float], path: Path) -> None:
    """One shift's figure (five panels) written to ``path``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 11.5), dpi=DPI)  # fixed margins: a constrained layout doubles the drawing time
    gs = fig.add_gridspec(5, 1, height_ratios=(1.2, 1, 1, 0.8, 1), left=0.1, right=0.9, top=0.94, bottom=0.05)
    gs.update(hspace=0.45)
    ax_w = fig.add_subplot(gs[0])
    ax_t, ax_x, ax_s = (fig.add_subplot(gs[i], sharex=ax_w) for i in (1, 2, 3))
    tr, ecu = run.truth, run.ecu
    _plot(ax_w, tr, "omega_e", span, RPM_PER_RAD_S, color="C0", label="ω_e")
    _plot(ax_w, tr, "omega_c", span, RPM_PER_RAD_S, color="C1", label="ω_c")
    _plot(ax_w, ecu, "omega_e_ref", span, RPM_PER_RAD_S, color="C0", ls="--", lw=1, label="ω_e ref")
    _plot(ax_w, ecu, "omega_c_ref", span, RPM_PER_RAD_S, color="C1", ls="--", lw=1, label="ω_c ref")
    ax_w.set_ylabel("speed [rpm]")
    _plot(ax_t, tr, "T_e", span, 1.0, color="C0", label="T_e")
    _plot(ax_t, tr, "T_c", span, 1.0, color="C2", label="T_c (true)")
    _plot(ax_t, ecu, "T_c_hat", span, 1.0, color="C3", ls="--", lw=1, label="T̂_c (ECU)")
    ax_t.set_ylabel("torque [N·m]")
    _plot(ax_x, tr, "x_c", span, MM_PER_M, color="C5", label="x_c")
    _plot(ax_x, ecu, "x_c_ref", span, MM_PER_M, color="C5", ls="--", lw=1, label="x_c ref")
    ax_x.set_ylabel("bearing x_c [mm]")
    _plot(ax_s, tr, "omega_sl", span, 1.0, color="C3", label="ω_sl = ω_e − ω_c")
    ax_s.set_ylabel("slip [rad/s]")
    ax_s.set_xlabel("t [s]")
    shaded = _shade_phases([ax_w, ax_t, ax_x, ax_s], run, span)
    _marks([ax_w, ax_t, ax_x, ax_s], run, span, kpi)
    from matplotlib.patches import Patch

    for ax in (ax_t, ax_x, ax_s):
        ax.legend(loc="best", fontsize=7)
    lines, _ = ax_w.get_legend_handles_labels()
    ax_w.legend(
        handles=[*lines, *(Patch(color=c, alpha=0.45, label=n) for n, c in shaded)], loc="best", fontsize=7, ncol=2
    )
    for ax in (ax_w, ax_t, ax_x, ax_s):
        ax.grid(alpha=0.3)
    ax_w.set_xlim(*span)
    _lockup_panel(fig.add_subplot(gs[4]), run, kpi)
    shading = "shaded: the ECU's phase" if shaded else "ECU phases not recorded"
    fig.suptitle(
        f"shift {kpi['name']} ({kpi.get('status', '')}), E_d {kpi['E_d']:.0f} J\n"
        f"{shading}; dotted: gear out / gear in; dashed: lock-up t̄",
        fontsize=10,
    )
    fig.savefig(path)


def kiss_figure(run: RunData, path: Path) -> bool:
    """The kiss-point estimate over the run (a step after each engagement) and the true kiss point;
    False (nothing written) when the run holds no estimate."""
    if "kiss_estimate" not in run.ecu or not len(run.ecu["kiss_estimate"]):
        return False
    from matplotlib.figure import Figure

    t, est = run.ecu["t_s"], run.ecu["kiss_estimate"] * MM_PER_M
    change = np.concatenate(([0], np.flatnonzero(np.diff(est)) + 1))
    fig = Figure(figsize=(8, 3.5), dpi=DPI)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.9, bottom=0.15)
    ax = fig.add_subplot()
    ax.step(t, est, where="post", color="C0", label="ECU estimate x̄_c")
    ax.plot(t[change], est[change], "o", color="C0", ms=4)
    true_kiss = run.info.get("extra", {}).get("clutch_kiss_m")
    levels = [float(np.min(est)), float(np.max(est))]
    if true_kiss is not None:
        ax.axhline(true_kiss * MM_PER_M, color="k", ls="--", lw=1, label=f"true kiss point ({true_kiss * 1e3:.2f} mm)")
        levels.append(true_kiss * MM_PER_M)
    ax.set_ylim(min(levels) - KISS_MARGIN_MM, max(levels) + KISS_MARGIN_MM)
    ax.ticklabel_format(axis="y", useOffset=False)
    for k in run.kpis:
        if math.isfinite(k["t_lockup"]):
            ax.axvline(k["t_lockup"], color="grey", ls=":", lw=0.8)
    ax.set_xlabel("t [s] (dotted: lock-up of each engagement)")
    ax.set_ylabel("kiss point [mm]")
    ax.set_title(f"kiss-point estimate over the engagements ({run.info.get('clutch') or '?'} clutch)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path)
    return True
