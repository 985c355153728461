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
from .jit import jit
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


@jit
def engine_torque(x, z, p, u):
    """Actual engine torque [N*m] and the lag's derivative: (te, dte, te_max, te_min)."""
    tgt, te_max, te_min = torque_target(x[X_WE], u[U_TE], z[Z_RUNNING], p)
    tau = p[P_TAU_E]
    if tau > 0.0:
        te = x[X_TE]
        if z[Z_RUNNING] == 1:
            te = min(max(te, te_min), te_max)
        return te, (tgt - x[X_TE]) / tau, te_max, te_min
    return tgt, 0.0, te_max, te_min


@jit
def main_inertia(z, p):
    """Inertia on the mainshaft node [kg m^2]: J_eq of the engaged gear, of the gear being synchronised
    to (eq. 14), or J_m alone in neutral."""
    if z[Z_GEAR] > 0:
        return equivalent_inertia(z[Z_GEAR], p)
    if z[Z_TARGET] > 0:
        return equivalent_inertia(z[Z_TARGET], p)
    return p[P_JM]


@jit
def mech_rhs(x, z, p, u, x_c, dx, aux):
    """Engine + clutch + driveline + vehicle right-hand side for a given bearing position x_c [m]:
    fills dx for every state except the actuator's (indices X_XC..X_VV) and the matching aux entries."""
    we = x[X_WE]
    wc = x[X_WC]
    wm = x[X_WM]
    ww = x[X_WW]
    gear = z[Z_GEAR]
    target = z[Z_TARGET]
    je = p[P_JE]
    jc = p[P_JC]

    te, dte, te_max, te_min = engine_torque(x, z, p, u)
    dx[X_TE] = dte

    tchar = clutch_torque_p(x_c, p)
    tcap = p[P_MU_RATIO] * tchar
    tdc = damper_torque(x[X_DCM], p) + p[P_BCM] * (wc - wm)

    jm = main_inertia(z, p)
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
        tsh = p[P_KTW] * x[X_DMW] + p[P_BTW] * rel
        tloss = loss_torque(tsh, ww, p)
        dww = (tsh - tl - tloss) / p[P_JW]
        dx[X_DMW] = rel
        t_main_out = tsh / it
        p_shaft = p[P_BTW] * rel * rel
    else:
        if target > 0:
            wt = ww * total_ratio(target, p)
            ts = min(max(u[U_TS], 0.0), p[P_TS_MAX]) * z[Z_SYNCDIR]
        if p[P_WHEEL_HELD] > 0.5:
            dww = 0.0
            wheel_dynamic = False
        else:
            dww = -tl / p[P_JW]
        dx[X_DMW] = 0.0
        t_main_out = ts

    tneed = (jc * te + je * tdc) / (je + jc)
    if z[Z_LOCKED] == 1:
        acc = (te - tdc) / (je + jc)
        dwe = acc
        dwc = acc
        tc = te - je * acc
    else:
        tc = tchar * z[Z_SLIPDIR]
        dwe = (te - tc) / je
        dwc = (tc - tdc) / jc
    dwm = (tdc - t_main_out) / jm

    dx[X_WE] = dwe
    dx[X_WC] = dwc
    dx[X_WM] = dwm
    dx[X_WW] = dww
    dx[X_DCM] = wc - wm

    dx[X_E_ENG] = te * we
    dx[X_E_CL] = tc * (we - wc)
    dx[X_E_LOAD] = tl * ww if wheel_dynamic else 0.0
    dx[X_E_LOSS] = tloss * ww
    dx[X_E_DAMP] = p[P_BCM] * (wc - wm) * (wc - wm) + p_shaft
    dx[X_E_SYNC] = ts * wm
    dx[X_E_JUMP] = 0.0

    aux[A_TE] = te
    aux[A_TEMAX] = te_max
    aux[A_TEMIN] = te_min
    aux[A_TC] = tc
    aux[A_TCHAR] = tchar
    aux[A_TCAP] = tcap
    aux[A_TNEED] = tneed
    aux[A_TS] = ts
    aux[A_TL] = tl
    aux[A_TLOSS] = tloss
    aux[A_TSH] = tsh
    aux[A_TDC] = tdc
    aux[A_SLIPACC] = dwe - dwc
    aux[A_VACC] = p[P_RW] * dww
    aux[A_WTGT] = wt


@jit
def evaluate(x, z, p, u, dx, aux):
    """Whole hybrid right-hand side (mechanics + actuator): fills dx and aux."""
    mech_rhs(x, z, p, u, x[X_XC], dx, aux)
    actuator_rhs(x[X_XC], x[X_VC], x[X_PA], x[X_YV], x[X_VV], u[U_I], p, dx, aux, X_XC)


@jit
def lock_torques(x, z, p, u, x_c):
    """(torque needed to keep omega_e = omega_c, static capacity) [N*m] at state x, cheaply."""
    te, dte, te_max, te_min = engine_torque(x, z, p, u)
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
def actuator_rk4(x, p, current, h):
    """One RK4 step of the actuator states (x_c, v_c, p_a, y_v, v_v) alone, in place; they do not
    depend on the driveline (one-way coupling through T_c(x_c)), so they can run ahead of it."""
    a0 = x[X_XC]
    a1 = x[X_VC]
    a2 = x[X_PA]
    a3 = x[X_YV]
    a4 = x[X_VV]
    hh = 0.5 * h
    k10, k11, k12, k13, k14, _, _, _ = actuator_derivs(a0, a1, a2, a3, a4, current, p)
    k20, k21, k22, k23, k24, _, _, _ = actuator_derivs(a0 + hh * k10, a1 + hh * k11, a2 + hh * k12,
                                                       a3 + hh * k13, a4 + hh * k14, current, p)
    k30, k31, k32, k33, k34, _, _, _ = actuator_derivs(a0 + hh * k20, a1 + hh * k21, a2 + hh * k22,
                                                       a3 + hh * k23, a4 + hh * k24, current, p)
    k40, k41, k42, k43, k44, _, _, _ = actuator_derivs(a0 + h * k30, a1 + h * k31, a2 + h * k32,
                                                       a3 + h * k33, a4 + h * k34, current, p)
    c = h / 6.0
    x[X_XC] = a0 + c * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
    x[X_VC] = a1 + c * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
    x[X_PA] = a2 + c * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
    x[X_YV] = a3 + c * (k13 + 2.0 * k23 + 2.0 * k33 + k43)
    x[X_VV] = a4 + c * (k14 + 2.0 * k24 + 2.0 * k34 + k44)


@jit
def mech_rk4(x, z, p, u, h, xc0, xc_mid, xc1, k1, k2, k3, k4, xt, aux):
    """One RK4 step of the mechanical states with the bearing trajectory sampled at the stage times."""
    mech_rhs(x, z, p, u, xc0, k1, aux)
    for i in range(NX):
        xt[i] = x[i] + 0.5 * h * k1[i]
    mech_rhs(xt, z, p, u, xc_mid, k2, aux)
    for i in range(NX):
        xt[i] = x[i] + 0.5 * h * k2[i]
    mech_rhs(xt, z, p, u, xc_mid, k3, aux)
    for i in range(NX):
        xt[i] = x[i] + h * k3[i]
    mech_rhs(xt, z, p, u, xc1, k4, aux)
    for i in range(X_XC):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(X_TE, NX):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@jit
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


@jit
def gearbox_update(x, z, p, u, x_c, t, ev, nev, w):
    """Gear out (only when the clutch carries little torque), retargeting, and gear in when the
    synchronizer has brought omega_m to omega_w*i_g*i_d (within a tolerance or at the crossing)."""
    aux = w[5]
    req = int(u[U_GEAR])
    req = min(max(req, 0), 5)
    gear = z[Z_GEAR]
    if gear > 0:
        if req != gear:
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
        else:
            z[Z_BLOCKED] = 0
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


@jit
def clutch_update(x, z, p, u, x_c, t, h, ev, nev, w):
    """Stick/slip switch: lock-up when the slip crosses zero (or settles inside the lock band) AND the
    torque needed to keep omega_e = omega_c is within the static capacity; break-away otherwise."""
    aux = w[5]
    je = p[P_JE]
    jc = p[P_JC]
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


@jit
def stall_update(x, z, p, t, ev, nev):
    """Stall: omega_e below the stall speed stops the engine for good (reported, never hidden)."""
    if z[Z_RUNNING] == 1 and x[X_WE] < p[P_W_STALL]:
        z[Z_RUNNING] = 0
        nev = push_event(ev, nev, t, EV_STALL, x[X_WE], x[X_WC], 0.0)
    return nev


@jit
def stop_update(x, z, p, t, ev, nev):
    """End-stop contact events (entering the penalty zone at x_c = 0 or x_c = x_max)."""
    xc = x[X_XC]
    if xc < 0.0:
        if z[Z_STOP_LO] == 0:
            z[Z_STOP_LO] = 1
            nev = push_event(ev, nev, t, EV_END_STOP, 0.0, xc, x[X_VC])
    else:
        z[Z_STOP_LO] = 0
    if xc > p[P_XMAX]:
        if z[Z_STOP_HI] == 0:
            z[Z_STOP_HI] = 1
            nev = push_event(ev, nev, t, EV_END_STOP, 1.0, xc, x[X_VC])
    else:
        z[Z_STOP_HI] = 0
    return nev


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
        xch[0] = x[X_XC]
        for k in range(nsub):
            actuator_rk4(x, p, u[U_I], h)
            xch[k + 1] = x[X_XC]
            nev = stop_update(x, z, p, t0 + (k + 1) * h, ev, nev)
        hm = h * ratio
        half = ratio // 2
        k1 = w[0]
        k2 = w[1]
        k3 = w[2]
        k4 = w[3]
        xt = w[4]
        aux = w[5]
        nev = gearbox_update(x, z, p, u, xch[0], t0, ev, nev, w)
        nev = clutch_update(x, z, p, u, xch[0], t0, hm, ev, nev, w)
        for j in range(nsub // ratio):
            i0 = j * ratio
            mech_rk4(x, z, p, u, hm, xch[i0], xch[i0 + half], xch[i0 + ratio], k1, k2, k3, k4, xt, aux)
            t = t0 + (i0 + ratio) * h
            nev = stall_update(x, z, p, t, ev, nev)
            nev = clutch_update(x, z, p, u, xch[i0 + ratio], t, hm, ev, nev, w)
            nev = gearbox_update(x, z, p, u, xch[i0 + ratio], t, ev, nev, w)
    evaluate(x, z, p, u, w[0], aux_out)
    if p[P_TAU_E] <= 0.0:
        x[X_TE] = aux_out[A_TE]
    return nev
