"""What each column of truth.csv (``Plant.truth()``) is: its SI unit and a comment, declared once here
for the MF4 copy of the record (``plant-emulator run --report DIR --mf4``) and whoever reads the file.

Unit "" marks a count, an index, a flag (0/1), a fraction or a string; the model's layout
(``plant_emulator/layout.py``) has the equations each state comes from.
"""

from __future__ import annotations

from hilbus.runtime.recorder import Column

_J = "J"
_NM = "N*m"
_RADS = "rad/s"

TRUTH_COLUMNS: dict[str, Column] = {
    "t": Column("s", "plant time (summed over the steps; t_s is the exact k*dt)"),
    "omega_e": Column(_RADS, "engine speed (eq. 1)"),
    "omega_c": Column(_RADS, "clutch disc speed (eq. 2)"),
    "omega_m": Column(_RADS, "mainshaft speed"),
    "omega_w": Column(_RADS, "wheel speed"),
    "omega_sl": Column(_RADS, "clutch slip omega_e - omega_c"),
    "dtheta_cm": Column("rad", "clutch-damper twist (eq. 5)"),
    "dtheta_mw": Column("rad", "half-shaft twist (eq. 6)"),
    "x_c": Column("m", "release-bearing position"),
    "v_c": Column("m/s", "release-bearing velocity"),
    "p_a": Column("Pa", "actuator chamber pressure, gauge (eq. 18)"),
    "y_v": Column("m", "valve spool position (eq. 16)"),
    "v_v": Column("m/s", "valve spool velocity"),
    "current": Column("A", "solenoid current applied"),
    "T_e": Column(_NM, "engine torque delivered"),
    "T_e_request": Column(_NM, "engine torque requested by the ECU"),
    "T_e_max": Column(_NM, "full-load torque at omega_e"),
    "T_e_min": Column(_NM, "closed-throttle torque at omega_e"),
    "T_c": Column(_NM, "clutch torque transmitted (true)"),
    "T_c_char": Column(_NM, "characteristic (kinetic) clutch torque TColumn(x_c)"),
    "T_c_capacity": Column(_NM, "static clutch capacity"),
    "T_c_needed": Column(_NM, "torque the clutch must carry to keep omega_e = omega_c"),
    "T_s": Column(_NM, "signed synchronizer torque on the mainshaft"),
    "T_L": Column(_NM, "road load at the wheels"),
    "T_loss": Column(_NM, "driveline loss torque at the wheels"),
    "T_shaft": Column(_NM, "half-shaft torque at the wheels"),
    "T_damper": Column(_NM, "clutch-damper torque (spring + viscous)"),
    "F_spring": Column("N", "diaphragm/release spring load at the bearing"),
    "Q": Column("m^3/s", "valve flow into the actuator chamber"),
    "gear": Column("", "gear engaged (0 neutral)"),
    "target_gear": Column("", "gear the gearbox is synchronising to"),
    "locked": Column("", "clutch stuck (1) or slipping (0)"),
    "engine_running": Column("", "engine running (1) or stalled (0)"),
    "mode": Column("", "engaged, slipping or neutral-sync"),
    "slip_accel": Column("rad/s^2", "slip acceleration d(omega_sl)/dt"),
    "vehicle_accel": Column("m/s^2", "vehicle acceleration"),
    "vehicle_speed": Column("m/s", "vehicle speed"),
    "omega_target": Column(_RADS, "synchronizer target speed of the requested gear"),
    "pedal": Column("", "accelerator pedal, 0..1"),
    "brake_pedal": Column("", "brake pedal, 0..1"),
    "T_brake": Column(_NM, "friction brake torque at the wheels"),
    "brake_held": Column("", "car held by the brake (1)"),
    "brake_work": Column(_J, "energy taken by the friction brake"),
    "shift_request": Column("", "driver's shift request: +1 up, -1 down, 0 none"),
    "engine_work": Column(_J, "engine work, integral of T_e*omega_e"),
    "dissipated": Column(_J, "clutch dissipation, integral of T_c*omega_sl (eq. 22)"),
    "load_work": Column(_J, "road-load work"),
    "loss_work": Column(_J, "driveline efficiency losses"),
    "damping_work": Column(_J, "viscous damper and shaft losses"),
    "synchro_work": Column(_J, "work taken from the mainshaft by the synchronizer"),
    "event_energy": Column(_J, "stored energy removed by discrete events (lock-up merge, gear in/out)"),
    "stored_energy": Column(_J, "energy stored in the driveline (kinetic and spring)"),
    "main_inertia": Column(
        "kg*m^2", "mainshaft inertia: J_eq of the engaged or synchronising gear (eq. 14), J_m in neutral"
    ),
}
