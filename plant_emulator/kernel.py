"""The plant's inner loop: one Numba call advances a whole bus cycle with fixed-step RK4 (joint, or multirate:
actuator first, then the driveline reading the bearing trajectory) and applies the discrete switches
(lock-up, break-away, slip reversal, brake hold/slide, gear out/in, stall, end stops) at the sub-step where they happen.
Everything works on flat float64/int64 arrays (:mod:`plant_emulator.layout`, :mod:`plant_emulator.param_array`).

Configurations (paper section II-A): slipping (1)-(6); engaged (7) with (3)-(6); out of gear /
synchronization (12)-(15) with the wheel held (or coasting, a parameter). The right-hand side is
:mod:`plant_emulator.rhs`; the switches are :mod:`plant_emulator.lockup`, :mod:`plant_emulator.gearbox`,
``engine.stall_update`` and ``actuator.stop_update``.
"""

from __future__ import annotations

from .actuator import actuator_derivs, stop_check, stop_update
from .brake import brake_update
from .engine import stall_update
from .gearbox import gearbox_update
from .jit import jit
from .layout import (
    A_TE,
    EV_COLS,
    EV_MAX,
    M_AUX,
    M_EV,
    M_U,
    M_W,
    M_X,
    M_XCH,
    NA,
    NU,
    NX,
    U_BRAKE,
    U_I,
    U_TE,
    U_TS,
    X_DCM,
    X_DMW,
    X_E_BRAKE,
    X_E_ENG,
    X_PA,
    X_TE,
    X_VC,
    X_VV,
    X_WC,
    X_WE,
    X_WM,
    X_WW,
    X_XC,
    X_YV,
    XCH_LEN,
    Z_BRAKE_HELD,
    Z_BRAKEDIR,
    Z_GEAR,
    Z_LOCKED,
    Z_RUNNING,
    Z_SLIPDIR,
    Z_SYNCDIR,
    Z_TARGET,
)
from .lockup import clutch_update
from .param_array import P_TAU_E
from .rhs import evaluate, mech_derivs

# the cycle, and the switches tools/bench_plant.py applies around its solve_ivp reference run
__all__ = [
    "brake_update",
    "clutch_update",
    "evaluate",
    "gearbox_update",
    "stall_update",
    "step_cycle",
    "step_cycle_mem",
    "stop_update",
]


@jit
def rk4_step(x, z, p, u, h, w):
    """One classical RK4 step of size h [s] in place; w is a (6, NX) work array."""
    k1 = w[0]
    k2 = w[1]
    k3 = w[2]
    k4 = w[3]
    xt = w[4]
    aux = w[5]
    evaluate(x, z, p, u, k1, aux)
    for i in range(NX):
        xt[i] = x[i] + 0.5 * h * k1[i]
    evaluate(xt, z, p, u, k2, aux)
    for i in range(NX):
        xt[i] = x[i] + 0.5 * h * k2[i]
    evaluate(xt, z, p, u, k3, aux)
    for i in range(NX):
        xt[i] = x[i] + h * k3[i]
    evaluate(xt, z, p, u, k4, aux)
    for i in range(NX):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@jit
def actuator_run(x, z, p, current, h, nsub, t0, xch, ev, nev):
    """nsub classical RK4 steps of size h [s] of the actuator states (x_c, v_c, p_a, y_v, v_v), in place,
    with the states in scalars. They do not depend on the driveline (one-way coupling through T_c(x_c)),
    so they run ahead of it: the bearing positions go to xch[0..nsub], end-stop contacts to ev."""
    a0 = x[X_XC]
    a1 = x[X_VC]
    a2 = x[X_PA]
    a3 = x[X_YV]
    a4 = x[X_VV]
    xch[0] = a0
    hh = 0.5 * h
    c = h / 6.0
    for k in range(nsub):
        k10, k11, k12, k13, k14, _, _, _ = actuator_derivs(a0, a1, a2, a3, a4, current, p)
        k20, k21, k22, k23, k24, _, _, _ = actuator_derivs(
            a0 + hh * k10, a1 + hh * k11, a2 + hh * k12, a3 + hh * k13, a4 + hh * k14, current, p
        )
        k30, k31, k32, k33, k34, _, _, _ = actuator_derivs(
            a0 + hh * k20, a1 + hh * k21, a2 + hh * k22, a3 + hh * k23, a4 + hh * k24, current, p
        )
        k40, k41, k42, k43, k44, _, _, _ = actuator_derivs(
            a0 + h * k30, a1 + h * k31, a2 + h * k32, a3 + h * k33, a4 + h * k34, current, p
        )
        a0 = a0 + c * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
        a1 = a1 + c * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
        a2 = a2 + c * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
        a3 = a3 + c * (k13 + 2.0 * k23 + 2.0 * k33 + k43)
        a4 = a4 + c * (k14 + 2.0 * k24 + 2.0 * k34 + k44)
        xch[k + 1] = a0
        nev = stop_check(a0, a1, z, p, t0 + (k + 1) * h, ev, nev)
    x[X_XC] = a0
    x[X_VC] = a1
    x[X_PA] = a2
    x[X_YV] = a3
    x[X_VV] = a4
    return nev


@jit
def mech_rk4(x, z, p, u, h, xc0, xc_mid, xc1):
    """One RK4 step of the mechanical states in place, with the bearing trajectory sampled at the stage
    times; the stages live in scalars (no work arrays)."""
    locked = z[Z_LOCKED]
    gear = z[Z_GEAR]
    target = z[Z_TARGET]
    slipdir = z[Z_SLIPDIR]
    syncdir = z[Z_SYNCDIR]
    running = z[Z_RUNNING]
    treq = u[U_TE]
    sreq = u[U_TS]
    we = x[X_WE]
    wc = x[X_WC]
    wm = x[X_WM]
    ww = x[X_WW]
    dcm = x[X_DCM]
    dmw = x[X_DMW]
    te = x[X_TE]
    bh = z[Z_BRAKE_HELD]
    bd = z[Z_BRAKEDIR]
    bp = u[U_BRAKE]
    hh = 0.5 * h
    k1 = mech_derivs(
        we, wc, wm, ww, dcm, dmw, te, locked, gear, target, slipdir, syncdir, running, treq, sreq, xc0, p, bh, bd, bp
    )
    k2 = mech_derivs(
        we + hh * k1[0],
        wc + hh * k1[1],
        wm + hh * k1[2],
        ww + hh * k1[3],
        dcm + hh * k1[4],
        dmw + hh * k1[5],
        te + hh * k1[6],
        locked,
        gear,
        target,
        slipdir,
        syncdir,
        running,
        treq,
        sreq,
        xc_mid,
        p,
        bh,
        bd,
        bp,
    )
    k3 = mech_derivs(
        we + hh * k2[0],
        wc + hh * k2[1],
        wm + hh * k2[2],
        ww + hh * k2[3],
        dcm + hh * k2[4],
        dmw + hh * k2[5],
        te + hh * k2[6],
        locked,
        gear,
        target,
        slipdir,
        syncdir,
        running,
        treq,
        sreq,
        xc_mid,
        p,
        bh,
        bd,
        bp,
    )
    k4 = mech_derivs(
        we + h * k3[0],
        wc + h * k3[1],
        wm + h * k3[2],
        ww + h * k3[3],
        dcm + h * k3[4],
        dmw + h * k3[5],
        te + h * k3[6],
        locked,
        gear,
        target,
        slipdir,
        syncdir,
        running,
        treq,
        sreq,
        xc1,
        p,
        bh,
        bd,
        bp,
    )
    c = h / 6.0
    x[X_WE] = we + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    x[X_WC] = wc + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    x[X_WM] = wm + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    x[X_WW] = ww + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    x[X_DCM] = dcm + c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    x[X_DMW] = dmw + c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    x[X_TE] = te + c * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
    for i in range(6):
        x[X_E_ENG + i] += c * (k1[7 + i] + 2.0 * k2[7 + i] + 2.0 * k3[7 + i] + k4[7 + i])
    x[X_E_BRAKE] += c * (k1[27] + 2.0 * k2[27] + 2.0 * k3[27] + k4[27])


@jit
def step_cycle_mem(mem, z, p, t0, dt, nsub, ratio):
    """:func:`step_cycle` on the single ``mem`` buffer (layout M_*): one cheap dispatch per cycle."""
    x = mem[M_X : M_X + NX]
    u = mem[M_U : M_U + NU]
    aux = mem[M_AUX : M_AUX + NA]
    w = mem[M_W : M_W + 6 * NX].reshape((6, NX))
    ev = mem[M_EV : M_EV + EV_MAX * EV_COLS].reshape((EV_MAX, EV_COLS))
    xch = mem[M_XCH : M_XCH + XCH_LEN]
    return step_cycle(x, z, p, u, t0, dt, nsub, ratio, ev, w, xch, aux)


@jit
def step_cycle(x, z, p, u, t0, dt, nsub, ratio, ev, w, xch, aux_out):
    """Advance the plant by one bus cycle dt [s]; returns the number of events written to ev.

    ratio == 1: classical RK4 on the whole state, nsub sub-steps (params.md section 10's scheme).
    ratio even: multirate RK4. The actuator (which does not depend on the driveline) is integrated first
    with nsub sub-steps, its bearing positions stored in xch; then the mechanics take nsub/ratio steps of
    ratio*h, reading x_c at their RK4 stage times exactly from xch. Discrete switches are applied after
    each (mechanical) sub-step. aux_out receives the algebraic outputs at the end of the cycle.
    """
    h = dt / nsub
    nev = 0
    if ratio <= 1:
        nev = gearbox_update(x, z, p, u, x[X_XC], t0, ev, nev, w)
        nev = clutch_update(x, z, p, u, x[X_XC], t0, h, ev, nev, w)
        nev = brake_update(x, z, p, u, t0, h, ev, nev)
        for k in range(nsub):
            rk4_step(x, z, p, u, h, w)
            t = t0 + (k + 1) * h
            nev = stop_update(x, z, p, t, ev, nev)
            nev = stall_update(x, z, p, t, ev, nev)
            nev = clutch_update(x, z, p, u, x[X_XC], t, h, ev, nev, w)
            nev = brake_update(x, z, p, u, t, h, ev, nev)
            nev = gearbox_update(x, z, p, u, x[X_XC], t, ev, nev, w)
    else:
        nev = actuator_run(x, z, p, u[U_I], h, nsub, t0, xch, ev, nev)
        hm = h * ratio
        half = ratio // 2
        nev = gearbox_update(x, z, p, u, xch[0], t0, ev, nev, w)
        nev = clutch_update(x, z, p, u, xch[0], t0, hm, ev, nev, w)
        nev = brake_update(x, z, p, u, t0, hm, ev, nev)
        for j in range(nsub // ratio):
            i0 = j * ratio
            mech_rk4(x, z, p, u, hm, xch[i0], xch[i0 + half], xch[i0 + ratio])
            t = t0 + (i0 + ratio) * h
            nev = stall_update(x, z, p, t, ev, nev)
            nev = clutch_update(x, z, p, u, xch[i0 + ratio], t, hm, ev, nev, w)
            nev = brake_update(x, z, p, u, t, hm, ev, nev)
            nev = gearbox_update(x, z, p, u, xch[i0 + ratio], t, ev, nev, w)
    evaluate(x, z, p, u, w[0], aux_out)
    if p[P_TAU_E] <= 0.0:
        x[X_TE] = aux_out[A_TE]
    return nev
