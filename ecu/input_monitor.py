"""Input monitor: what the ECU does with plant inputs that arrive late or not at all.

The node hands the controller the age of each measurement message (AUTOSAR COM: the time since its
last valid frame). Three levels, each calibratable in ``[rx]`` (the reasoning behind the numbers is in
docs/ecu.md, "Late inputs"):

* **fresh**: the fast (1 ms) inputs are at most ``hold_after`` old (one cycle of transport delay plus
  jitter): the controller runs normally on the latest values;
* **held**: older than that, but within the fault-tolerant time: the controller holds its outputs and
  pauses its loops and phase clocks, so nothing integrates on stale data (a late plant process is the
  usual cause, and its physics are late by the same amount);
* **lost**: fast inputs older than ``fault_time_fast`` or slow (10 ms) ones older than
  ``fault_time_slow``: ``Fault.RX_TIMEOUT`` and the safe state. One episode is counted.

Leaving the safe state needs every input fresh without a break for ``recovery_time``; the phase the ECU
then resumes in is chosen from what it measures (``phases.recovery_phase``).
"""

from __future__ import annotations

import dataclasses
from enum import Enum
from typing import NamedTuple

from ecu.calibration import PositionLoop, RxCalibration
from ecu.lookup import clamp
from hilbus.contract.signals import Commands, EcuStatus, InputAges


class Verdict(Enum):
    FRESH = "fresh"
    HELD = "held"  #: outputs held, loops paused
    LOST = "lost"  #: fault-tolerant time exceeded: safe state
    RECOVERED = "recovered"  #: the cycle the fault clears (inputs fresh for the recovery time)


class MonitorState(NamedTuple):
    lost: bool = False  #: Fault.RX_TIMEOUT latched
    fresh_for: float = 0.0  #: s, inputs fresh without a break (recovery debounce)
    episodes: int = 0  #: safe-state episodes caused by missing inputs
    held_cycles: int = 0  #: cycles run with outputs held (diagnostics)


EPS = 1e-9  #: s, ages are whole cycles in lockstep: a limit reached exactly counts as within it


def _fresh(ages: InputAges, cal: RxCalibration) -> bool:
    return ages.fast <= cal.hold_after + EPS and ages.slow <= cal.slow_fresh + EPS


def monitor_step(s: MonitorState, ages: InputAges, cal: RxCalibration, dt: float) -> tuple[MonitorState, Verdict]:
    """One cycle of the input monitor: the new state and what the controller must do this cycle."""
    if ages.fast > cal.fault_time_fast + EPS or ages.slow > cal.fault_time_slow + EPS:
        episodes = s.episodes if s.lost else s.episodes + 1
        return MonitorState(True, 0.0, episodes, s.held_cycles), Verdict.LOST
    if s.lost:
        fresh_for = s.fresh_for + dt if _fresh(ages, cal) else 0.0
        if fresh_for >= cal.recovery_time - 1e-12:
            return MonitorState(False, 0.0, s.episodes, s.held_cycles), Verdict.RECOVERED
        return s._replace(fresh_for=fresh_for), Verdict.LOST
    if ages.fast > cal.hold_after + EPS:
        return s._replace(held_cycles=s.held_cycles + 1), Verdict.HELD
    return s, Verdict.FRESH


def held_outputs(p: PositionLoop, i_pos: float, cmd: Commands, status: EcuStatus) -> tuple[Commands, EcuStatus]:
    """Outputs of a held cycle: the last ones, except the valve current. The position loop's proportional
    part acts on a stale error, so only its integral part i_pos (A; what holds the bearing where it is
    against the release load) stays: the bearing stops instead of running on at its last speed. Engine and
    synchronizer torque requests are held."""
    return (
        dataclasses.replace(cmd, solenoid_current=clamp(p.i_null + i_pos, p.i_min, p.i_max)),
        dataclasses.replace(status, inputs_held=True),
    )


def safe_state_outputs(
    cal: RxCalibration,
    ages: InputAges,
    current: float,
    i_pos: float,
    sat_time: float,
    te_ref: float,
    locked: tuple[PositionLoop, float] | None = None,
) -> tuple[float, float, float, float]:
    """The safe state on lost inputs, (current A, i_pos A, sat_time s, te_ref N*m): without fresh feedback a
    loop would integrate on stale values, so the clutch is opened open-loop (its position stale) and the
    engine left to its own idle governor (its speed stale). ``locked`` = (position loop, its integral i_pos
    of the last cycle) for a FAULT entered with the clutch locked: the bearing is held there by that integral
    current, as while held, and the engine request (ramping down) is left alone."""
    if locked is not None:
        p, i_last = locked
        if ages.clutch_loop > cal.hold_after:
            current, i_pos = clamp(p.i_null + i_last, p.i_min, p.i_max), i_last
        return current, i_pos, sat_time, te_ref
    if ages.clutch_loop > cal.hold_after:
        current, i_pos, sat_time = cal.open_current, 0.0, 0.0
    if ages.speeds > cal.hold_after:
        te_ref = 0.0
    return current, i_pos, sat_time, te_ref
