"""Driver demand and engine limits as the ECU knows them: pedal map and full-load curve (calibration)."""

from __future__ import annotations

from ecu.calibration import Engine
from ecu.lookup import interp


def full_load(e: Engine, omega_e: float) -> float:
    """Largest engine torque the ECU may request at this speed (N*m)."""
    return interp(omega_e, e.full_load_omega, e.full_load_torque)


def drag(e: Engine, omega_e: float) -> float:
    """Closed-throttle torque at this speed (N*m, negative): the least the ECU may request."""
    return interp(omega_e, e.drag_omega, e.drag_torque)


def pedal_torque(e: Engine, pedal: float, omega_e: float) -> float:
    """Engine torque the driver asks for (N*m): T_drag + f(pedal)*(full load - T_drag)."""
    f = interp(pedal, e.pedal_breakpoints, e.pedal_fraction)
    t_min = drag(e, omega_e)
    return t_min + f * (full_load(e, omega_e) - t_min)
