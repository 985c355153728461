"""The nominal design model (calibration ``[model]``, eqs. 9-10 and 12-15) as the references use it.

Speeds and loads seen from the clutch side of a gear: what the slipping-closing plan, the
synchronization and the go-to-slipping references aim at, and the gear a recovery picks.
"""

from __future__ import annotations

from ecu.calibration import Model, per_gear


def omega_sync(md: Model, omega_w: float, gear: int) -> float:
    """Clutch speed (rad/s) at which ``gear`` is synchronous with the wheel speed omega_w: omega_w*i_g*i_d."""
    return omega_w * per_gear(md.gear_ratios, gear) * md.final_drive


def road_load_at_clutch(md: Model, omega_w: float, gear: int) -> float:
    """Nominal road load (c0 + c2*omega_w^2) seen at the clutch in ``gear`` (N*m)."""
    return (md.road_load_c0 + md.road_load_c2 * omega_w * omega_w) / (per_gear(md.gear_ratios, gear) * md.final_drive)
