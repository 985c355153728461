"""Calibration-table lookups: clamped linear interpolation and small signal helpers (pure functions)."""

from __future__ import annotations

from bisect import bisect_right


def interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Linear interpolation of the table (xs ascending, ys), held constant outside the breakpoints."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = bisect_right(xs, x)
    x0, x1 = xs[i - 1], xs[i]
    y0 = ys[i - 1]
    return y0 + (ys[i] - y0) * (x - x0) / (x1 - x0)


def clamp(x: float, lo: float, hi: float) -> float:
    """x limited to [lo, hi]."""
    return lo if x < lo else min(x, hi)


def ramp_toward(value: float, target: float, rate: float, dt: float) -> float:
    """Move value towards target by at most rate*dt (a rate limiter)."""
    step = rate * dt
    if target > value + step:
        return value + step
    if target < value - step:
        return value - step
    return target


def smoothstep(s: float) -> float:
    """3s^2 - 2s^3 on [0, 1] (0 before, 1 after): a blend with zero slope at both ends."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)
