"""The plant's inner loop: hybrid right-hand side, fixed-step RK4, and the discrete switches
(lock-up, break-away, slip reversal, gear out/in, stall, end stops) handled at the sub-step where they
happen. Everything works on flat float64/int64 arrays (see :mod:`plant_emulator.layout`) so one Numba
call advances a whole bus cycle.

Configurations (paper section II-A): slipping (1)-(6); engaged (7) with (3)-(6); out of gear /
synchronization (12)-(15) with the wheel held (or coasting, a parameter). Friction directions
(clutch slip, synchronizer) are discrete states held constant within a sub-step, so no tanh is needed.
"""

from __future__ import annotations

from .actuator import actuator_derivs, actuator_rhs
from .clutch import clutch_torque_p
from .driveline import damper_energy, damper_torque, equivalent_inertia, total_ratio
from .engine import torque_target
from .jit import jit, jit_inline
from .layout import (
    A_SLIPACC,
    A_TC,
    A_TCAP,
    A_TCHAR,
    A_TDC,
    A_TE,
    A_TEMAX,
    A_TEMIN,
    A_TL,
    A_TLOSS,
    A_TNEED,
    A_TS,
    A_TSH,
    A_VACC,
    A_WTGT,
    EV_BREAKAWAY,
    EV_COLS,
    EV_END_STOP,
    EV_GEAR_IN,
    EV_GEAR_OUT,
    EV_GEAR_OUT_BLOCKED,
    EV_LOCKUP,
    EV_MAX,
    EV_SLIP_REVERSAL,
    EV_STALL,
    M_AUX,
    M_EV,
    M_U,
    M_W,
    M_X,
    M_XCH,
    NA,
    NU,
    NX,
    P_BCM,
    P_BTW,
    P_GEAROUT_TMAX,
    P_JC,
    P_JE,
    P_JM,
    P_JW,
    P_KTW,
    P_LOCK_BAND,
    P_MU_RATIO,
    P_RW,
    P_SYNC_TOL,
    P_T_STICK,
    P_TAU_E,
    P_TS_MAX,
    P_W_STALL,
    P_WHEEL_HELD,
    P_XMAX,
    U_GEAR,
    U_I,
    U_TE,
    U_TS,
    X_DCM,
    X_DMW,
    X_E_CL,
    X_E_DAMP,
    X_E_ENG,
    X_E_JUMP,
    X_E_LOAD,
    X_E_LOSS,
    X_E_SYNC,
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
    Z_BLOCKED,
    Z_GEAR,
    Z_LOCKED,
    Z_RUNNING,
    Z_SLIPDIR,
    Z_STOP_HI,
    Z_STOP_LO,
    Z_SYNCDIR,
    Z_TARGET,
)
from .vehicle import loss_torque, road_load


@jit_inline
def engine_torque_s(we, te_state, request, running, p):
    """Actual engine torque [N*m] and the lag's derivative: (te, dte, te_max, te_min), from scalars."""
    tgt, te_max, te_min = torque_target(we, request, running, p)
    tau = p[P_TAU_E]
    if tau > 0.0:
        te = te_state
        if running == 1:
            te = min(max(te, te_min), te_max)
        return te, (tgt - te_state) / tau, te_max, te_min
    return tgt, 0.0, te_max, te_min


@jit
def engine_torque(x, z, p, u):
    """Actual engine torque [N*m] and the lag's derivative: (te, dte, te_max, te_min)."""
    return engine_torque_s(x[X_WE], x[X_TE], u[U_TE], z[Z_RUNNING], p)


@jit_inline
def main_inertia_g(gear, target, p):
    """Inertia on the mainshaft node [kg m^2]: J_eq of the engaged gear, of the gear being synchronised
    to (eq. 14), or J_m alone in neutral."""
    if gear > 0:
        return equivalent_inertia(gear, p)
    if target > 0:
        return equivalent_inertia(target, p)
    return p[P_JM]


@jit
def main_inertia(z, p):
    """:func:`main_inertia_g` for the discrete state z."""
    return main_inertia_g(z[Z_GEAR], z[Z_TARGET], p)


@jit_inline
def mech_derivs(we, wc, wm, ww, dcm, dmw, te_state, locked, gear, target, slipdir, syncdir, running,
                te_request, ts_request, x_c, p):
    """Engine + clutch + driveline + vehicle right-hand side from scalars, for a bearing position x_c [m].

    Returns the derivatives (omega_e, omega_c, omega_m, omega_w, dtheta_cm, dtheta_mw, T_e lag, then the
    six energy integrands E_ENG, E_CL, E_LOAD, E_LOSS, E_DAMP, E_SYNC) followed by the algebraic outputs
    (te, te_max, te_min, tc, tchar, tcap, tneed, ts, tl, tloss, tsh, tdc, vehicle accel, omega_target)."""
    je = p[P_JE]
    jc = p[P_JC]

    te, dte, te_max, te_min = engine_torque_s(we, te_state, te_request, running, p)

    tchar = clutch_torque_p(x_c, p)
    tcap = p[P_MU_RATIO] * tchar
    tdc = damper_torque(dcm, p) + p[P_BCM] * (wc - wm)

    jm = main_inertia_g(gear, target, p)
    tsh = 0.0
    ts = 0.0
    wt = 0.0
    tl = road_load(ww, p)
    tloss = 0.0
    p_shaft = 0.0
    wheel_dynamic = True
    if gear > 0:
        it = total_ratio(gear, p)
        rel = wm / it - ww
        tsh = p[P_KTW] * dmw + p[P_BTW] * rel
        tloss = loss_torque(tsh, ww, p)
        dww = (tsh - tl - tloss) / p[P_JW]
        ddmw = rel
        t_main_out = tsh / it
        p_shaft = p[P_BTW] * rel * rel
    else:
        if target > 0:
            wt = ww * total_ratio(target, p)
            ts = min(max(ts_request, 0.0), p[P_TS_MAX]) * syncdir
        if p[P_WHEEL_HELD] > 0.5:
            dww = 0.0
            wheel_dynamic = False
        else:
            dww = -tl / p[P_JW]
        ddmw = 0.0
        t_main_out = ts

    tneed = (jc * te + je * tdc) / (je + jc)
    if locked == 1:
        acc = (te - tdc) / (je + jc)
        dwe = acc
        dwc = acc
        tc = te - je * acc
    else:
        tc = tchar * slipdir
        dwe = (te - tc) / je
        dwc = (tc - tdc) / jc
    dwm = (tdc - t_main_out) / jm

    e_load = tl * ww if wheel_dynamic else 0.0
    e_damp = p[P_BCM] * (wc - wm) * (wc - wm) + p_shaft
    return (dwe, dwc, dwm, dww, wc - wm, ddmw, dte, te * we, tc * (we - wc), e_load, tloss * ww, e_damp, ts * wm,
            te, te_max, te_min, tc, tchar, tcap, tneed, ts, tl, tloss, tsh, tdc, p[P_RW] * dww, wt)


@jit
def mech_rhs(x, z, p, u, x_c, dx, aux):
    """Engine + clutch + driveline + vehicle right-hand side for a given bearing position x_c [m]:
    fills dx for every state except the actuator's (indices X_XC..X_VV) and the matching aux entries."""
    r = mech_derivs(x[X_WE], x[X_WC], x[X_WM], x[X_WW], x[X_DCM], x[X_DMW], x[X_TE], z[Z_LOCKED], z[Z_GEAR],
                    z[Z_TARGET], z[Z_SLIPDIR], z[Z_SYNCDIR], z[Z_RUNNING], u[U_TE], u[U_TS], x_c, p)
    dx[X_WE] = r[0]
    dx[X_WC] = r[1]
    dx[X_WM] = r[2]
    dx[X_WW] = r[3]
    dx[X_DCM] = r[4]
    dx[X_DMW] = r[5]
    dx[X_TE] = r[6]
    dx[X_E_ENG] = r[7]
    dx[X_E_CL] = r[8]
    dx[X_E_LOAD] = r[9]
    dx[X_E_LOSS] = r[10]
    dx[X_E_DAMP] = r[11]
    dx[X_E_SYNC] = r[12]
    dx[X_E_JUMP] = 0.0
    aux[A_TE] = r[13]
    aux[A_TEMAX] = r[14]
    aux[A_TEMIN] = r[15]
    aux[A_TC] = r[16]
    aux[A_TCHAR] = r[17]
    aux[A_TCAP] = r[18]
    aux[A_TNEED] = r[19]
    aux[A_TS] = r[20]
    aux[A_TL] = r[21]
    aux[A_TLOSS] = r[22]
    aux[A_TSH] = r[23]
    aux[A_TDC] = r[24]
    aux[A_SLIPACC] = r[0] - r[1]
    aux[A_VACC] = r[25]
    aux[A_WTGT] = r[26]


@jit
def evaluate(x, z, p, u, dx, aux):
    """Whole hybrid right-hand side (mechanics + actuator): fills dx and aux."""
    mech_rhs(x, z, p, u, x[X_XC], dx, aux)
    actuator_rhs(x[X_XC], x[X_VC], x[X_PA], x[X_YV], x[X_VV], u[U_I], p, dx, aux, X_XC)


@jit_inline
def lock_torques(x, z, p, u, x_c):
    """(torque needed to keep omega_e = omega_c, static capacity) [N*m] at state x, cheaply."""
    te, dte, te_max, te_min = engine_torque_s(x[X_WE], x[X_TE], u[U_TE], z[Z_RUNNING], p)
    tdc = damper_torque(x[X_DCM], p) + p[P_BCM] * (x[X_WC] - x[X_WM])
    je = p[P_JE]
    jc = p[P_JC]
    return (jc * te + je * tdc) / (je + jc), p[P_MU_RATIO] * clutch_torque_p(x_c, p)


@jit
def stored_energy(x, z, p):
    """Kinetic + elastic energy of the modelled inertias and springs [J]."""
    e = 0.5 * p[P_JE] * x[X_WE] ** 2 + 0.5 * p[P_JC] * x[X_WC] ** 2
    e += 0.5 * main_inertia(z, p) * x[X_WM] ** 2 + 0.5 * p[P_JW] * x[X_WW] ** 2
    e += damper_energy(x[X_DCM], p)
    if z[Z_GEAR] > 0:
        e += 0.5 * p[P_KTW] * x[X_DMW] ** 2
    return e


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
        k20, k21, k22, k23, k24, _, _, _ = actuator_derivs(a0 + hh * k10, a1 + hh * k11, a2 + hh * k12,
                                                           a3 + hh * k13, a4 + hh * k14, current, p)
        k30, k31, k32, k33, k34, _, _, _ = actuator_derivs(a0 + hh * k20, a1 + hh * k21, a2 + hh * k22,
                                                           a3 + hh * k23, a4 + hh * k24, current, p)
        k40, k41, k42, k43, k44, _, _, _ = actuator_derivs(a0 + h * k30, a1 + h * k31, a2 + h * k32,
                                                           a3 + h * k33, a4 + h * k34, current, p)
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
    hh = 0.5 * h
    k1 = mech_derivs(we, wc, wm, ww, dcm, dmw, te, locked, gear, target, slipdir, syncdir, running,
                     treq, sreq, xc0, p)
    k2 = mech_derivs(we + hh * k1[0], wc + hh * k1[1], wm + hh * k1[2], ww + hh * k1[3], dcm + hh * k1[4],
                     dmw + hh * k1[5], te + hh * k1[6], locked, gear, target, slipdir, syncdir, running,
                     treq, sreq, xc_mid, p)
    k3 = mech_derivs(we + hh * k2[0], wc + hh * k2[1], wm + hh * k2[2], ww + hh * k2[3], dcm + hh * k2[4],
                     dmw + hh * k2[5], te + hh * k2[6], locked, gear, target, slipdir, syncdir, running,
                     treq, sreq, xc_mid, p)
    k4 = mech_derivs(we + h * k3[0], wc + h * k3[1], wm + h * k3[2], ww + h * k3[3], dcm + h * k3[4],
                     dmw + h * k3[5], te + h * k3[6], locked, gear, target, slipdir, syncdir, running,
                     treq, sreq, xc1, p)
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


@jit_inline
def push_event(ev, nev, t, kind, a, b, c):
    """Append one event row [t, kind, a, b, c] (silently dropped beyond EV_MAX rows)."""
    if nev < EV_MAX:
        ev[nev, 0] = t
        ev[nev, 1] = kind
        ev[nev, 2] = a
        ev[nev, 3] = b
        ev[nev, 4] = c
    return nev + 1


@jit
def sync_dir(x, z, p):
    """Sign of omega_m - omega_target for the synchronizer friction (+1 if no target)."""
    if z[Z_GEAR] == 0 and z[Z_TARGET] > 0:
        if x[X_WM] - x[X_WW] * total_ratio(z[Z_TARGET], p) < 0.0:
            return -1
    return 1


@jit_inline
def gearbox_update(x, z, p, u, x_c, t, ev, nev, w):
    """Gear out (only when the clutch carries little torque), retargeting, and gear in when the
    synchronizer has brought omega_m to omega_w*i_g*i_d (within a tolerance or at the crossing).
    The every-sub-step test (in gear, gear requested) is inlined; the rest is :func:`gearbox_switch`."""
    req = int(u[U_GEAR])
    req = min(max(req, 0), 5)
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


@jit_inline
def stall_update(x, z, p, t, ev, nev):
    """Stall: omega_e below the stall speed stops the engine for good (reported, never hidden)."""
    if z[Z_RUNNING] == 1 and x[X_WE] < p[P_W_STALL]:
        z[Z_RUNNING] = 0
        nev = push_event(ev, nev, t, EV_STALL, x[X_WE], x[X_WC], 0.0)
    return nev


@jit_inline
def stop_check(xc, vc, z, p, t, ev, nev):
    """End-stop contact events (entering the penalty zone at x_c = 0 or x_c = x_max) for bearing
    position xc [m] and velocity vc [m/s]."""
    if xc < 0.0:
        if z[Z_STOP_LO] == 0:
            z[Z_STOP_LO] = 1
            nev = push_event(ev, nev, t, EV_END_STOP, 0.0, xc, vc)
    else:
        z[Z_STOP_LO] = 0
    if xc > p[P_XMAX]:
        if z[Z_STOP_HI] == 0:
            z[Z_STOP_HI] = 1
            nev = push_event(ev, nev, t, EV_END_STOP, 1.0, xc, vc)
    else:
        z[Z_STOP_HI] = 0
    return nev


@jit
def stop_update(x, z, p, t, ev, nev):
    """:func:`stop_check` at the state x."""
    return stop_check(x[X_XC], x[X_VC], z, p, t, ev, nev)


@jit
def step_cycle_mem(mem, z, p, t0, dt, nsub, ratio):
    """:func:`step_cycle` on the single ``mem`` buffer (layout M_*): one cheap dispatch per cycle."""
    x = mem[M_X:M_X + NX]
    u = mem[M_U:M_U + NU]
    aux = mem[M_AUX:M_AUX + NA]
    w = mem[M_W:M_W + 6 * NX].reshape((6, NX))
    ev = mem[M_EV:M_EV + EV_MAX * EV_COLS].reshape((EV_MAX, EV_COLS))
    xch = mem[M_XCH:M_XCH + XCH_LEN]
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
        for k in range(nsub):
            rk4_step(x, z, p, u, h, w)
            t = t0 + (k + 1) * h
            nev = stop_update(x, z, p, t, ev, nev)
            nev = stall_update(x, z, p, t, ev, nev)
            nev = clutch_update(x, z, p, u, x[X_XC], t, h, ev, nev, w)
            nev = gearbox_update(x, z, p, u, x[X_XC], t, ev, nev, w)
    else:
        nev = actuator_run(x, z, p, u[U_I], h, nsub, t0, xch, ev, nev)
        hm = h * ratio
        half = ratio // 2
        nev = gearbox_update(x, z, p, u, xch[0], t0, ev, nev, w)
        nev = clutch_update(x, z, p, u, xch[0], t0, hm, ev, nev, w)
        for j in range(nsub // ratio):
            i0 = j * ratio
            mech_rk4(x, z, p, u, hm, xch[i0], xch[i0 + half], xch[i0 + ratio])
            t = t0 + (i0 + ratio) * h
            nev = stall_update(x, z, p, t, ev, nev)
            nev = clutch_update(x, z, p, u, xch[i0 + ratio], t, hm, ev, nev, w)
            nev = gearbox_update(x, z, p, u, xch[i0 + ratio], t, ev, nev, w)
    evaluate(x, z, p, u, w[0], aux_out)
    if p[P_TAU_E] <= 0.0:
        x[X_TE] = aux_out[A_TE]
    return nev
