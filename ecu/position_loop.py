"""Throwout-bearing position loop: PI (+ optional velocity feedforward) -> solenoid current.

Above the valve null current the clutch opens (x_c grows), below it closes; the output is saturated
to the valve's useful range and the integrator is protected against windup.
"""

from __future__ import annotations

from ecu.calibration import PositionLoop
from ecu.pi import PiGains, pi_step


def position_loop(
    p: PositionLoop, integ: float, x_ref: float, dx_ref: float, x_c: float, dt: float
) -> tuple[float, float, bool]:
    """Returns (solenoid current [A], integrator [A], saturated)."""
    i_ff = p.i_null + p.v_ff * dx_ref
    cur, integ = pi_step(PiGains(p.kp, p.ki), integ, x_ref - x_c, dt, i_ff, p.i_min, p.i_max)
    return cur, integ, cur <= p.i_min or cur >= p.i_max
