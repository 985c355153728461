"""The clutch's stick/slip switch (the engaged model, eq. 7): lock-up when the slip crosses zero or settles
and the clutch can hold the merged speeds, break-away when the torque needed exceeds the static capacity,
and the kinetic friction's direction reversed at a crossing it cannot hold. Each lock-up books the stored
energy it removes (X_E_JUMP)."""

from __future__ import annotations

from .events import push_event
from .jit import jit, jit_inline
from .layout import (
    A_SLIPACC,
    A_TCAP,
    A_TNEED,
    EV_BREAKAWAY,
    EV_LOCKUP,
    EV_SLIP_REVERSAL,
    NX,
    X_E_JUMP,
    X_WC,
    X_WE,
    Z_LOCKED,
    Z_SLIPDIR,
)
from .param_array import P_JC, P_JE, P_LOCK_BAND, P_T_STICK
from .rhs import lock_torques, mech_rhs, stored_energy


@jit_inline
def clutch_update(x, z, p, u, x_c, t, h, ev, nev, w):
    """Stick/slip switch: lock-up when the slip crosses zero (or settles inside the lock band) AND the
    torque needed to keep omega_e = omega_c is within the static capacity; break-away otherwise.
    The every-sub-step tests are inlined; the rarer lock-up test is :func:`lockup_test`."""
    if z[Z_LOCKED] == 1:
        tneed, tcap = lock_torques(x, z, p, u, x_c)
        if abs(tneed) > tcap:
            z[Z_LOCKED] = 0
            z[Z_SLIPDIR] = 1 if tneed >= 0.0 else -1
            nev = push_event(ev, nev, t, EV_BREAKAWAY, tneed, tcap, x_c)
        return nev
    sl = x[X_WE] - x[X_WC]
    crossed = sl * z[Z_SLIPDIR] < 0.0
    band = p[P_LOCK_BAND]
    if not crossed and abs(sl) >= band:
        return nev
    return lockup_test(x, z, p, u, x_c, t, h, ev, nev, w, sl, crossed)


@jit
def lockup_test(x, z, p, u, x_c, t, h, ev, nev, w, sl, crossed):
    """Slipping with the slip speed sl crossed (or inside the lock band): lock up if the clutch can hold
    the merged speeds, else (crossed) reverse the kinetic friction direction."""
    je = p[P_JE]
    jc = p[P_JC]
    aux = w[5]
    mech_rhs(x, z, p, u, x_c, w[3], aux)
    acc = aux[A_SLIPACC]
    cond = crossed
    if not cond:
        approaching = sl * acc < 0.0
        cond = (approaching and abs(sl) <= abs(acc) * h) or abs(acc) * p[P_T_STICK] < abs(sl) or sl == 0.0
    if not cond:
        return nev
    xt = w[4]
    for i in range(NX):
        xt[i] = x[i]
    wmerge = (je * x[X_WE] + jc * x[X_WC]) / (je + jc)
    xt[X_WE] = wmerge
    xt[X_WC] = wmerge
    mech_rhs(xt, z, p, u, x_c, w[2], aux)
    if abs(aux[A_TNEED]) <= aux[A_TCAP]:
        e0 = stored_energy(x, z, p)
        x[X_WE] = wmerge
        x[X_WC] = wmerge
        z[Z_LOCKED] = 1
        x[X_E_JUMP] += e0 - stored_energy(x, z, p)
        nev = push_event(ev, nev, t, EV_LOCKUP, acc, sl, aux[A_TNEED])
    elif crossed:
        z[Z_SLIPDIR] = -z[Z_SLIPDIR]
        nev = push_event(ev, nev, t, EV_SLIP_REVERSAL, z[Z_SLIPDIR], sl, aux[A_TNEED])
    return nev
