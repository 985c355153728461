"""Engine: full-load curve, closed-throttle drag, idle governor and the lagged torque request (eq. 1's T_e)."""

from __future__ import annotations

from .jit import jit
from .layout import (
    P_DR_N,
    P_DR_T,
    P_DR_W,
    P_FL_N,
    P_FL_T,
    P_FL_W,
    P_GOV_KP,
    P_GOV_ON,
    P_GOV_TMAX,
    P_W_EPS_E,
    P_W_IDLE,
)


@jit
def interp_table(x, p, off_x, off_y, n):
    """Piecewise-linear interpolation in a table stored in ``p``, held constant beyond both ends."""
    if x <= p[off_x]:
        return p[off_y]
    for k in range(1, n):
        x1 = p[off_x + k]
        if x <= x1:
            x0 = p[off_x + k - 1]
            y0 = p[off_y + k - 1]
            return y0 + (p[off_y + k] - y0) * (x - x0) / (x1 - x0)
    return p[off_y + n - 1]


@jit
def full_load_torque(omega_e, p):
    """Te,max(omega_e) [N*m]: the published 221 N*m at 3500 rpm, 125 kW at an assumed 6000 rpm."""
    return interp_table(omega_e, p, P_FL_W, P_FL_T, int(p[P_FL_N]))


@jit
def drag_torque(omega_e, p):
    """Te,min(omega_e) [N*m] (negative): closed-throttle friction and pumping torque."""
    return interp_table(omega_e, p, P_DR_W, P_DR_T, int(p[P_DR_N]))


@jit
def torque_target(omega_e, request, running, p):
    """Torque the engine heads for: the request (or idle governor) saturated to [Te,min, Te,max].

    Returns (target, te_max, te_min). A stalled engine only has friction (regularised at zero speed).
    """
    te_max = full_load_torque(omega_e, p)
    te_min = drag_torque(omega_e, p)
    if running == 0:
        s = omega_e / p[P_W_EPS_E]
        s = min(max(s, -1.0), 1.0)
        return te_min * s, te_max, te_min
    req = request
    if p[P_GOV_ON] > 0.5:
        gov = p[P_GOV_KP] * (p[P_W_IDLE] - omega_e)
        gov = min(gov, p[P_GOV_TMAX])
        if gov > req:
            req = gov
    return min(max(req, te_min), te_max), te_max, te_min
