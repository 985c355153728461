"""Discrete PI controller with output saturation, conditional-integration anti-windup and bumpless start.

The integrator state is a single float passed in and out, so each loop owns its state explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class PiGains:
    """u = u_ff + kp*e + I with I' = ki*e (forward Euler at the cycle time)."""

    kp: float
    ki: float


def pi_step(
    g: PiGains, integ: float, error: float, dt: float, u_ff: float, u_min: float, u_max: float
) -> tuple[float, float]:
    """One PI cycle: returns (output saturated to [u_min, u_max], new integrator).

    Anti-windup: while the output is saturated the integrator only moves back out of saturation,
    and it is kept within the width of the output range, so it cannot run away.
    """
    u = u_ff + g.kp * error + integ
    inc = g.ki * error * dt
    if u > u_max:
        u = u_max
        inc = min(inc, 0.0)
    elif u < u_min:
        u = u_min
        inc = max(inc, 0.0)
    integ += inc
    span = u_max - u_min
    if integ > span:
        integ = span
    elif integ < -span:
        integ = -span
    return u, integ


def pi_bumpless(g: PiGains, u_now: float, error: float, u_ff: float) -> float:
    """Integrator value that makes the PI output equal u_now at this error (bumpless transfer)."""
    return u_now - u_ff - g.kp * error
