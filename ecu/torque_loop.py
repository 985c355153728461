"""Clutch-torque loop C4: T_c^ref -> x_c^ref through the inverse nominal characteristic plus a PI
correction on the estimated torque (eq. 24), which absorbs wear and temperature errors of the curve."""

from __future__ import annotations

from ecu.clutch_map import InverseMap
from ecu.pi import PiGains, pi_step


def torque_loop(
    g: PiGains,
    integ: float,
    tc_ref: float,
    tc_ref_filtered: float,
    t_c_hat: float,
    inverse: InverseMap,
    shift: float,
    limit: float,
    dt: float,
) -> tuple[float, float]:
    """Bearing-position reference (m) and new integrator.

    The error compares T_c hat with the reference passed through the estimator's own filter, so a
    correct characteristic gives no error during torque ramps. More torque needs a smaller x_c (the
    clutch closes), hence the negative sign of the correction.
    """
    corr, integ = pi_step(g, integ, t_c_hat - tc_ref_filtered, dt, 0.0, -limit, limit)
    return inverse.position(tc_ref, shift) + corr, integ
