"""How fast the engine follows the torque request: the ECU identifies the lag it has to live with.

The engine controller delivers the requested torque through a first-order lag tau (plus the bus delay) and
reports what it delivers. With the request u sent in one cycle and the reported torque y, one cycle of
a first-order lag with a reporting gain g is

    y[k] - y[k-1] = b*g*u[k-1] - b*y[k-1],   b = 1 - exp(-dt/tau)

so a least-squares fit of (b*g, b) over recent cycles gives tau (and g, the report-to-request ratio). The
fit is weighted with a forgetting factor (memory ``memory_s``) and held towards the nominal lag by a
prior worth ``prior_cycles`` cycles of ``excitation`` N*m, so it moves only when the engine shows
something else. Cycles where the first-order model does not hold are left out: a request outside the
engine's drag..full-load range at its speed (the engine clips it), the idle governor's range, a gap in the
sampling (an overrun or held inputs), a too-small request step (nothing to learn, only noise).

The engine-speed loop uses tau to look ahead and to keep its crossover within ``crossover_lag / tau``
(:func:`loop_scale`): a loop tuned for a 20 ms engine rings on a 50 ms one and locks the clutch with a
lurch several times the paper's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ecu.calibration import EngineLag


class LagState(NamedTuple):
    """Weighted sums of the fit (phi = (u[k-1], -y[k-1]), target y[k] - y[k-1]) and the last sample."""

    s11: float  #: sum phi1^2
    s12: float  #: sum phi1*phi2
    s22: float  #: sum phi2^2
    r1: float  #: sum phi1*dy
    r2: float  #: sum phi2*dy
    tau: float  #: s, the current estimate
    y_prev: float  #: N*m, reported torque of the last computed cycle
    k_prev: int  #: cycle of y_prev


def lag_init(c: EngineLag, y: float, k: int = 0) -> LagState:
    """No data yet: the nominal lag."""
    return LagState(0.0, 0.0, 0.0, 0.0, 0.0, c.nominal_s, y, k)


def lag_step(c: EngineLag, s: LagState, y: float, u_prev: float, usable: bool, k: int, dt: float) -> LagState:
    """This cycle's reported torque y (N*m) after the request u_prev (N*m) of the cycle before. ``usable``:
    the engine could follow u_prev unclipped (the caller knows the engine maps and the governor)."""
    if not usable or k != s.k_prev + 1 or abs(u_prev - s.y_prev) < c.min_step:
        return s._replace(y_prev=y, k_prev=k)
    lam = math.exp(-dt / c.memory_s)
    p1, p2, dy = u_prev, -s.y_prev, y - s.y_prev
    s11, s12, s22 = lam * s.s11 + p1 * p1, lam * s.s12 + p1 * p2, lam * s.s22 + p2 * p2
    r1, r2 = lam * s.r1 + p1 * dy, lam * s.r2 + p2 * dy
    tau = _solve(c, s11, s12, s22, r1, r2, dt)
    return LagState(s11, s12, s22, r1, r2, tau, y, k)


def _solve(c: EngineLag, s11: float, s12: float, s22: float, r1: float, r2: float, dt: float) -> float:
    """tau from the weighted fit plus the nominal prior (theta0 = (b0, b0), g = 1), within [min_s, max_s]."""
    b0 = 1.0 - math.exp(-dt / c.nominal_s)
    w = c.prior_cycles * c.excitation**2
    a11, a22 = s11 + w, s22 + w
    det = a11 * a22 - s12 * s12
    if det <= 0.0:
        return c.nominal_s
    rhs1, rhs2 = r1 + w * b0, r2 + w * b0
    b = (a11 * rhs2 - s12 * rhs1) / det
    if not 0.0 < b < 1.0:
        return c.max_s if b <= 0.0 else c.min_s
    return min(max(-dt / math.log(1.0 - b), c.min_s), c.max_s)


def loop_scale(c: EngineLag, tau: float, crossover: float) -> float:
    """Factor (<= 1) on the engine-speed loop's crossover (rad/s) so that crossover * tau <= crossover_lag."""
    if tau <= 0.0 or crossover <= 0.0:
        return 1.0
    return min(1.0, c.crossover_lag / (crossover * tau))
