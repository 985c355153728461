"""Kiss-point learning: x_c bar = bearing position where the clutch starts to transmit torque.

As in section III-F, x_c bar is estimated from the position at which the torque estimate T_c hat
(eq. 24) started to rise in the most recent engagements. The bearing position is passed through the
same first-order filter as T_c hat, so the two are aligned in time; the position at which T_c hat
crosses the threshold is then moved to the kiss point by the nominal curve's own offset at that
torque. The estimator bias is measured while the clutch is known to be open.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ecu.calibration import KissPoint
from ecu.estimator import lowpass


class KissState(NamedTuple):
    estimate: float  #: m, learned kiss point x_c bar (filtered over engagements)
    armed: bool  #: clutch seen open since the last observation
    bias: float  #: N*m, T_c hat measured with the clutch open
    x_f: float  #: m, bearing position through the estimator's filter
    run: int  #: consecutive cycles with T_c hat - bias above the threshold
    x_run: float  #: m, x_f at the first cycle of that run
    n_obs: int  #: number of observations so far
    last_obs: float  #: m, last raw observation (nan before the first)
    run_high: int = 0  #: consecutive cycles with T_c hat - bias above twice the threshold, in any phase
    last_used: float = math.nan  #: m, last observation as used: within the plausible step of the estimate


def kiss_init(estimate: float, x_c: float) -> KissState:
    """Start from a calibrated (possibly wrong) estimate."""
    return KissState(estimate, False, 0.0, x_c, 0, x_c, 0, math.nan)


def kiss_step(
    s: KissState,
    p: KissPoint,
    x_c: float,
    t_c_hat: float,
    clutch_open: bool,
    detect: bool,
    offset_at_threshold: float,
    tau: float,
    dt: float,
) -> tuple[KissState, bool]:
    """Advance one cycle; returns (state, observed) where observed marks a new kiss observation.

    clutch_open: the clutch is known open (bias measurement, arming); detect: an engagement is
    approaching the kiss point; offset_at_threshold: nominal (kiss - x) at the threshold torque (m).
    """
    x_f = lowpass(s.x_f, x_c, tau, dt)
    if clutch_open:
        return s._replace(x_f=x_f, bias=lowpass(s.bias, t_c_hat, p.bias_tau, dt), armed=True, run=0), False
    if not (detect and s.armed):
        return s._replace(x_f=x_f, run=0), False
    if t_c_hat - s.bias <= p.threshold:
        return s._replace(x_f=x_f, run=0), False
    run = s.run + 1
    x_run = x_f if s.run == 0 else s.x_run
    if run < p.debounce:
        return s._replace(x_f=x_f, run=run, x_run=x_run), False
    obs = x_run + offset_at_threshold
    limit = p.max_step if s.n_obs < p.settled_after else p.settled_step
    used = s.estimate + max(-limit, min(limit, obs - s.estimate))
    est = max(p.x_min, min(p.x_max, s.estimate + p.gain * (used - s.estimate)))
    return KissState(est, False, s.bias, x_f, 0, x_run, s.n_obs + 1, obs, s.run_high, used), True
