"""The ECU's internal signals as recorded (ecu.csv, ecu.mf4): ``Ecu.signals()`` after each cycle, one row
per cycle, with each column's SI unit and comment declared once here.

Both records use it: the in-process run (``amt_hil.closed_loop --out``) and the bus node (``ecu run
--report DIR``), so the report reads the same columns from either. Unit "" marks a count, an index, a
flag or an enum (``phase``: ``hilbus.contract.signals.Phase``).
"""

from __future__ import annotations

from hilbus.runtime.recorder import Column, StepRecorder

_NM = "N*m"
_RADS = "rad/s"

ECU_COLUMNS: dict[str, Column] = {
    "t": Column("s", "ECU cycle time k*dt"),
    "t_plant": Column("s", "the plant's time as the ECU counts its samples: the time base of phases and plans"),
    "phase": Column("", "engagement phase (Fig. 5; hilbus.contract.signals.Phase)"),
    "target_gear": Column("", "gear the shift goes to"),
    "omega_e_ref": Column(_RADS, "engine speed reference"),
    "d_omega_e_ref": Column("rad/s^2", "engine speed reference derivative (feedforward)"),
    "omega_c_ref": Column(_RADS, "clutch speed reference"),
    "T_c_ref": Column(_NM, "clutch torque reference T_c^ref"),
    "x_c_ref": Column("m", "bearing position reference x_c^ref"),
    "T_e_ref": Column(_NM, "engine torque request (the command)"),
    "T_s": Column(_NM, "synchronizer torque command"),
    "T_c_hat": Column(_NM, "clutch torque estimate (eq. 24)"),
    "T_c_bias": Column(_NM, "T_c_hat measured with the clutch open"),
    "kiss_estimate": Column("m", "kiss-point estimate"),
    "kiss_observations": Column("", "kiss-point observations so far"),
    "kiss_last_observation": Column("m", "last raw kiss-point observation (nan before the first)"),
    "curve_shift": Column("m", "shift of the nominal clutch curve in use"),
    "i_engine": Column(_NM, "C2 engine-speed loop integrator"),
    "i_clutch": Column(_NM, "C3 clutch-speed loop integrator"),
    "i_torque": Column("m", "C4 torque loop integrator"),
    "i_position": Column("A", "position loop integrator"),
    "i_synchro": Column(_NM, "synchronizer loop integrator"),
    "faults": Column("", "fault bits of ECU_Status"),
    "fault_episodes": Column("", "safe-state episodes caused by missing inputs"),
    "held_cycles": Column("", "cycles run with outputs held"),
    "engine_lag": Column("s", "the engine's own torque lag as identified (request-to-report fit less report_lag)"),
    "report_lag": Column("s", "identified lag of the torque report behind the delivered torque"),
}


class EcuSignalRecorder(StepRecorder):
    """The record of the ECU's signals (ecu.csv): row k = ``Ecu.signals()`` of cycle k at t_s = k*dt."""

    what = "ECU signal file"
    declared = ECU_COLUMNS
