"""The hybrid right-hand side: engine + clutch + driveline + vehicle (slipping (1)-(6), engaged (7) with
(3)-(6), synchronization (12)-(15)) for a given bearing position, the actuator (16)-(19), and the stored
energy the events' energy bookkeeping uses. The configuration is the discrete state z: friction directions
(clutch slip, synchronizer) are held constant within a sub-step, so no tanh is needed.
"""

from __future__ import annotations

from .actuator import actuator_rhs
from .clutch import clutch_torque_p
from .driveline import damper_energy, damper_torque, main_inertia, main_inertia_g, total_ratio
from .engine import engine_torque
from .jit import jit, jit_inline
from .layout import (
    A_SLIPACC,
    A_TB,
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
    U_BRAKE,
    U_I,
    U_TE,
    U_TS,
    X_DCM,
    X_DMW,
    X_E_BRAKE,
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
    Z_BRAKE_HELD,
    Z_BRAKEDIR,
    Z_GEAR,
    Z_LOCKED,
    Z_RUNNING,
    Z_SLIPDIR,
    Z_SYNCDIR,
    Z_TARGET,
)
from .param_array import (
    P_BCM,
    P_BTW,
    P_JC,
    P_JE,
    P_JW,
    P_KTW,
    P_MU_RATIO,
    P_RW,
    P_TB_MAX,
    P_TS_MAX,
    P_WHEEL_HELD,
)
from .vehicle import loss_torque, road_load


@jit_inline
def brake_capacity(brake_pedal, p):
    """Torque the friction brake can hold at the wheels [N*m]: pedal [0..1] times brake_max_torque_nm."""
    return min(max(brake_pedal, 0.0), 1.0) * p[P_TB_MAX]


@jit_inline
def wheel_held(gear, p):
    """The wheel is held kinematically (out of gear with the paper's rigid-wheel assumption, eqs. 12-15)."""
    return gear <= 0 and p[P_WHEEL_HELD] > 0.5


@jit_inline
def mech_derivs(
    we,
    wc,
    wm,
    ww,
    dcm,
    dmw,
    te_state,
    locked,
    gear,
    target,
    slipdir,
    syncdir,
    running,
    te_request,
    ts_request,
    x_c,
    p,
    brake_held,
    brakedir,
    brake_pedal,
):
    """Engine + clutch + driveline + vehicle right-hand side from scalars, for a bearing position x_c [m].

    Returns the derivatives (omega_e, omega_c, omega_m, omega_w, dtheta_cm, dtheta_mw, T_e lag, then the
    six energy integrands E_ENG, E_CL, E_LOAD, E_LOSS, E_DAMP, E_SYNC) followed by the algebraic outputs
    (te, te_max, te_min, tc, tchar, tcap, tneed, ts, tl, tloss, tsh, tdc, vehicle accel, omega_target), then
    the brake's dissipated power T_b*omega_w and its torque T_b. The friction brake (Coulomb, like the clutch):
    held (brake_held = 1) it gives whatever torque keeps omega_w = 0 (:mod:`plant_emulator.brake` checks it
    against the capacity); sliding, its full capacity against the direction brakedir (+1/-1)."""
    je = p[P_JE]
    jc = p[P_JC]

    te, dte, te_max, te_min = engine_torque(we, te_state, te_request, running, p)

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
    tb = 0.0
    wheel_dynamic = True
    if gear > 0:
        it = total_ratio(gear, p)
        rel = wm / it - ww
        tsh = p[P_KTW] * dmw + p[P_BTW] * rel
        tloss = loss_torque(tsh, ww, p)
        if brake_held == 1:
            tb = tsh - tl - tloss
            dww = 0.0
        else:
            tb = brake_capacity(brake_pedal, p) * brakedir
            dww = (tsh - tl - tloss - tb) / p[P_JW]
        ddmw = rel
        t_main_out = tsh / it
        p_shaft = p[P_BTW] * rel * rel
    else:
        if target > 0:
            wt = ww * total_ratio(target, p)
            ts = min(max(ts_request, 0.0), p[P_TS_MAX]) * syncdir
        if wheel_held(gear, p):
            dww = 0.0
            wheel_dynamic = False
        elif brake_held == 1:
            tb = -tl
            dww = 0.0
        else:
            tb = brake_capacity(brake_pedal, p) * brakedir
            dww = (-tl - tb) / p[P_JW]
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
    return (
        dwe,
        dwc,
        dwm,
        dww,
        wc - wm,
        ddmw,
        dte,
        te * we,
        tc * (we - wc),
        e_load,
        tloss * ww,
        e_damp,
        ts * wm,
        te,
        te_max,
        te_min,
        tc,
        tchar,
        tcap,
        tneed,
        ts,
        tl,
        tloss,
        tsh,
        tdc,
        p[P_RW] * dww,
        wt,
        tb * ww,
        tb,
    )


@jit
def mech_rhs(x, z, p, u, x_c, dx, aux):
    """Engine + clutch + driveline + vehicle right-hand side for a given bearing position x_c [m]:
    fills dx for every state except the actuator's (indices X_XC..X_VV) and the matching aux entries."""
    r = mech_derivs(
        x[X_WE],
        x[X_WC],
        x[X_WM],
        x[X_WW],
        x[X_DCM],
        x[X_DMW],
        x[X_TE],
        z[Z_LOCKED],
        z[Z_GEAR],
        z[Z_TARGET],
        z[Z_SLIPDIR],
        z[Z_SYNCDIR],
        z[Z_RUNNING],
        u[U_TE],
        u[U_TS],
        x_c,
        p,
        z[Z_BRAKE_HELD],
        z[Z_BRAKEDIR],
        u[U_BRAKE],
    )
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
    dx[X_E_BRAKE] = r[27]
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
    aux[A_TB] = r[28]


@jit
def evaluate(x, z, p, u, dx, aux):
    """Whole hybrid right-hand side (mechanics + actuator): fills dx and aux."""
    mech_rhs(x, z, p, u, x[X_XC], dx, aux)
    actuator_rhs(x[X_XC], x[X_VC], x[X_PA], x[X_YV], x[X_VV], u[U_I], p, dx, aux, X_XC)


@jit_inline
def lock_torques(x, z, p, u, x_c):
    """(torque needed to keep omega_e = omega_c, static capacity) [N*m] at state x, cheaply."""
    te, dte, te_max, te_min = engine_torque(x[X_WE], x[X_TE], u[U_TE], z[Z_RUNNING], p)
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
