"""Gearbox switches (eqs. 12-15): gear out only while the clutch carries little torque (else refused, an
event), retargeting, and gear in when the synchronizer has matched omega_m to omega_w*i_g*i_d. Each switch
books the stored energy it removes (X_E_JUMP)."""

from __future__ import annotations

from .driveline import total_ratio
from .events import push_event
from .jit import jit, jit_inline
from .layout import (
    A_TC,
    EV_GEAR_IN,
    EV_GEAR_OUT,
    EV_GEAR_OUT_BLOCKED,
    U_GEAR,
    X_DMW,
    X_E_JUMP,
    X_WM,
    X_WW,
    Z_BLOCKED,
    Z_GEAR,
    Z_SYNCDIR,
    Z_TARGET,
)
from .param_array import P_GEAROUT_TMAX, P_SYNC_TOL
from .params import N_GEARS
from .rhs import mech_rhs, stored_energy


@jit
def sync_dir(x, z, p):
    """Sign of omega_m - omega_target for the synchronizer friction (+1 if no target)."""
    if z[Z_GEAR] == 0 and z[Z_TARGET] > 0 and x[X_WM] - x[X_WW] * total_ratio(z[Z_TARGET], p) < 0.0:
        return -1
    return 1


@jit_inline
def gearbox_update(x, z, p, u, x_c, t, ev, nev, w):
    """Gear out (only when the clutch carries little torque), retargeting, and gear in when the
    synchronizer has brought omega_m to omega_w*i_g*i_d (within a tolerance or at the crossing).
    The every-sub-step test (in gear, gear requested) is inlined; the rest is :func:`gearbox_switch`."""
    req = int(u[U_GEAR])
    req = min(max(req, 0), N_GEARS)
    gear = z[Z_GEAR]
    if gear > 0 and req == gear:
        z[Z_BLOCKED] = 0
        return nev
    return gearbox_switch(x, z, p, u, x_c, t, ev, nev, w, req, gear)


@jit
def gearbox_switch(x, z, p, u, x_c, t, ev, nev, w, req, gear):
    """:func:`gearbox_update` when a gear change is requested (req != gear, in gear) or under way (out of
    gear); req is the clamped request."""
    if gear > 0:
        aux = w[5]
        mech_rhs(x, z, p, u, x_c, w[3], aux)
        t_now = abs(aux[A_TC])
        if t_now <= p[P_GEAROUT_TMAX]:
            e0 = stored_energy(x, z, p)
            z[Z_GEAR] = 0
            z[Z_TARGET] = req
            x[X_DMW] = 0.0
            z[Z_SYNCDIR] = sync_dir(x, z, p)
            z[Z_BLOCKED] = 0
            x[X_E_JUMP] += e0 - stored_energy(x, z, p)
            nev = push_event(ev, nev, t, EV_GEAR_OUT, gear, t_now, req)
        elif z[Z_BLOCKED] == 0:
            z[Z_BLOCKED] = 1
            nev = push_event(ev, nev, t, EV_GEAR_OUT_BLOCKED, t_now, req, gear)
        return nev
    if req != z[Z_TARGET]:
        e0 = stored_energy(x, z, p)
        z[Z_TARGET] = req
        z[Z_SYNCDIR] = sync_dir(x, z, p)
        x[X_E_JUMP] += e0 - stored_energy(x, z, p)
    if z[Z_TARGET] > 0:
        wt = x[X_WW] * total_ratio(z[Z_TARGET], p)
        dw = x[X_WM] - wt
        if abs(dw) <= p[P_SYNC_TOL] or dw * z[Z_SYNCDIR] < 0.0:
            e0 = stored_energy(x, z, p)
            x[X_WM] = wt
            z[Z_GEAR] = z[Z_TARGET]
            z[Z_TARGET] = 0
            x[X_DMW] = 0.0
            x[X_E_JUMP] += e0 - stored_energy(x, z, p)
            nev = push_event(ev, nev, t, EV_GEAR_IN, z[Z_GEAR], dw, wt)
    return nev
