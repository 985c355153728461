"""How fast the engine follows the torque request: the ECU identifies the lag it has to live with.

The engine controller delivers the requested torque through a first-order lag tau (plus the bus delay) and
reports what it delivers. With the request u sent in one cycle and the reported torque y, one cycle of
a first-order lag with a reporting gain g is

    y[k] - y[k-1] = b*g*u[k-1] - b*y[k-1],   b = 1 - exp(-dt/tau)

so a fit of (b*g, b) over recent cycles gives tau (and g, the report-to-request ratio). The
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
    """Weighted sums of the fit (regressor phi = (u[k-1], -y[k-1]), instrument z = (u[k-2], -y[k-2]), target
    dy = y[k] - y[k-1]: s_ij = sum z_i*phi_j, r_i = sum z_i*dy) and the last two samples."""

    s11: float
    s12: float
    s21: float
    s22: float
    r1: float
    r2: float
    tau: float  #: s, the current estimate
    y_prev: float  #: N*m, reported torque of the last computed cycle
    k_prev: int  #: cycle of y_prev
    u_prev2: float = math.nan  #: N*m, request two cycles back (nan: no consecutive pair yet)
    y_prev2: float = math.nan  #: N*m, reported torque two cycles back


def lag_init(c: EngineLag, y: float, k: int = 0) -> LagState:
    """No data yet: the nominal lag."""
    return LagState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, c.nominal_s, y, k)


def lag_step(c: EngineLag, s: LagState, y: float, u_prev: float, usable: bool, k: int, dt: float) -> LagState:
    """This cycle's reported torque y (N*m) after the request u_prev (N*m) of the cycle before. ``usable``:
    the engine could follow u_prev unclipped (the caller knows the engine maps and the governor).

    Instrumental variables, not least squares: the report's noise is in the regressor y[k-1] and in dy with
    opposite signs, which biases least squares towards a fast engine (1 N*m of noise on the few-N*m steps of
    a closed loop read a 40 ms engine as 5-20 ms); the samples one cycle older carry none of that noise."""
    consecutive = usable and k == s.k_prev + 1
    if not consecutive:
        return LagState(s.s11, s.s12, s.s21, s.s22, s.r1, s.r2, s.tau, y, k)
    nxt = s._replace(y_prev=y, k_prev=k, u_prev2=u_prev, y_prev2=s.y_prev)
    # the cycle is chosen on the older sample too: choosing on |u - y[k-1]| would pick the cycles whose noise
    # happens to widen the gap, a bias of its own
    if math.isnan(s.y_prev2) or abs(u_prev - s.y_prev2) < c.min_step:
        return nxt
    lam = math.exp(-dt / c.memory_s)
    p1, p2, z1, z2, dy = u_prev, -s.y_prev, s.u_prev2, -s.y_prev2, y - s.y_prev
    s11, s12 = lam * s.s11 + z1 * p1, lam * s.s12 + z1 * p2
    s21, s22 = lam * s.s21 + z2 * p1, lam * s.s22 + z2 * p2
    r1, r2 = lam * s.r1 + z1 * dy, lam * s.r2 + z2 * dy
    tau = _solve(c, s11, s12, s21, s22, r1, r2, dt)
    return nxt._replace(s11=s11, s12=s12, s21=s21, s22=s22, r1=r1, r2=r2, tau=tau)


def _solve(c: EngineLag, s11: float, s12: float, s21: float, s22: float, r1: float, r2: float, dt: float) -> float:
    """tau from the weighted fit plus the nominal prior (theta0 = (b0, b0), g = 1), within [min_s, max_s]."""
    b0 = 1.0 - math.exp(-dt / c.nominal_s)
    w = c.prior_cycles * c.excitation**2
    a11, a22 = s11 + w, s22 + w
    det = a11 * a22 - s12 * s21
    if det <= 0.0:
        return c.nominal_s
    rhs1, rhs2 = r1 + w * b0, r2 + w * b0
    b = (a11 * rhs2 - s21 * rhs1) / det
    if not 0.0 < b < 1.0:
        return c.max_s if b <= 0.0 else c.min_s
    return min(max(-dt / math.log(1.0 - b), c.min_s), c.max_s)


def loop_scale(c: EngineLag, tau: float, crossover: float) -> float:
    """Factor (<= 1) on the engine-speed loop's crossover (rad/s) so that crossover * tau <= crossover_lag."""
    if tau <= 0.0 or crossover <= 0.0:
        return 1.0
    return min(1.0, c.crossover_lag / (crossover * tau))
