"""Engine: full-load curve, closed-throttle drag, idle governor, the lagged torque request (eq. 1's T_e),
and the stall (the engine stops for good below the stall speed)."""

from __future__ import annotations

from .events import push_event
from .jit import jit, jit_inline
from .layout import EV_STALL, X_WC, X_WE, Z_RUNNING
from .param_array import (
    P_DR_N,
    P_DR_T,
    P_DR_W,
    P_FL_N,
    P_FL_T,
    P_FL_W,
    P_GOV_KP,
    P_GOV_ON,
    P_GOV_TMAX,
    P_TAU_E,
    P_W_EPS_E,
    P_W_IDLE,
    P_W_STALL,
)
from .table import interp_table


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


@jit_inline
def engine_torque(we, te_state, request, running, p):
    """Actual engine torque [N*m] and the lag's derivative: (te, dte, te_max, te_min), from scalars."""
    tgt, te_max, te_min = torque_target(we, request, running, p)
    tau = p[P_TAU_E]
    if tau > 0.0:
        te = te_state
        if running == 1:
            te = min(max(te, te_min), te_max)
        return te, (tgt - te_state) / tau, te_max, te_min
    return tgt, 0.0, te_max, te_min


@jit_inline
def stall_update(x, z, p, t, ev, nev):
    """Stall: omega_e below the stall speed stops the engine for good (reported, never hidden)."""
    if z[Z_RUNNING] == 1 and x[X_WE] < p[P_W_STALL]:
        z[Z_RUNNING] = 0
        nev = push_event(ev, nev, t, EV_STALL, x[X_WE], x[X_WC], 0.0)
    return nev
