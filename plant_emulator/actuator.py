"""Electro-hydraulic clutch actuator, eqs. (16)-(19): proportional three-port valve (spool with solenoid,
spring preload and Bernoulli force), chamber pressure with an air-laden bulk modulus, and the piston
loaded by the diaphragm release spring, with end stops as a one-sided penalty spring-damper.

Current above the null (~0.8 A) moves the spool to y_v > 0 and opens L->A (clutch opens); below it the
spool opens A->T (clutch closes). With I = 0 the clutch closes (normally-engaged clutch). The end stops'
contacts are events.
"""

from __future__ import annotations

import math

from .clutch import release_load
from .events import push_event
from .jit import jit, jit_inline
from .layout import A_FSPR, A_FSTOP, A_Q, EV_END_STOP, X_VC, X_XC, Z_STOP_HI, Z_STOP_LO
from .param_array import (
    P_ALPHA,
    P_AP,
    P_BP,
    P_BV,
    P_CLEAR,
    P_CLK,
    P_CQ,
    P_CSTOP,
    P_CVEL,
    P_DPTR,
    P_EL,
    P_FKO,
    P_IMAX,
    P_KI,
    P_KSTOP,
    P_KV,
    P_MP,
    P_MV,
    P_NPOLY,
    P_PATM,
    P_PATM_N,
    P_PHI,
    P_PL,
    P_PT,
    P_UNDERLAP,
    P_VT,
    P_WPORT,
    P_XMAX,
    P_YMAX,
)


@jit
def bulk_modulus(p_gauge, p):
    """Effective bulk modulus E(p) [Pa] of oil with entrained air (isentropic mixture law, params.md 4):
    E = El (1 + a (pa/P)^(1/n)) / (1 + a pa^(1/n) El / (n P^((n+1)/n))), P absolute."""
    pabs = max(p[P_PATM] + p_gauge, 0.05 * p[P_PATM])
    n = p[P_NPOLY]
    r = math.exp(-math.log(pabs) / n)  # P^(-1/n)
    alpha_pan = p[P_ALPHA] * p[P_PATM_N]
    num = 1.0 + alpha_pan * r
    den = 1.0 + alpha_pan * r * p[P_EL] / (n * pabs)
    return p[P_EL] * num / den


@jit
def orifice_root(dp, dp_tr):
    """Regularised signed sqrt: dp/(dp^2 + dp_tr^2)^(1/4), -> sign(dp) sqrt|dp| for |dp| >> dp_tr."""
    return dp / math.sqrt(math.sqrt(dp * dp + dp_tr * dp_tr))


@jit
def valve_flow(y_v, p_a, p):
    """Flow into chamber A [m^3/s] (eq. 18's Q): L->A through y_v + d, A->T through d - y_v, plus laminar
    leakage across both lands. The port opening saturates at +-y_max."""
    y = min(max(y_v, -p[P_YMAX]), p[P_YMAX])
    d = p[P_UNDERLAP]
    cq = p[P_CQ]
    dp_la = p[P_PL] - p_a
    dp_at = p_a - p[P_PT]
    a_la = max(y + d, 0.0)
    a_at = max(d - y, 0.0)
    q = cq * (a_la * orifice_root(dp_la, p[P_DPTR]) - a_at * orifice_root(dp_at, p[P_DPTR]))
    return q + p[P_CLK] * (dp_la - dp_at)


@jit
def flow_force(y_v, p_a, p):
    """Bernoulli (flow) force on the spool [N], eq. (17), centring: phi Cv w y dp cos(theta(y))."""
    y = min(max(y_v, -p[P_YMAX]), p[P_YMAX])
    dp = p[P_PL] - p_a if y >= 0.0 else p_a - p[P_PT]
    theta = 0.3663 + 0.8373 * (1.0 - math.exp(-abs(y) / (1.848 * p[P_CLEAR])))
    return p[P_PHI] * p[P_CVEL] * p[P_WPORT] * y * dp * math.cos(theta)


@jit
def end_stop_force(x_c, v_c, p):
    """One-sided penalty spring-damper at x_c = 0 and x_c = x_max [N] (pushes only, never pulls)."""
    if x_c < 0.0:
        f = -p[P_KSTOP] * x_c - p[P_CSTOP] * v_c
        return max(f, 0.0)
    if x_c > p[P_XMAX]:
        f = -p[P_KSTOP] * (x_c - p[P_XMAX]) - p[P_CSTOP] * v_c
        return min(f, 0.0)
    return 0.0


@jit
def actuator_derivs(x_c, v_c, p_a, y_v, v_v, current, p):
    """Derivatives of (x_c, v_c, p_a, y_v, v_v), eqs. (16), (18), (19), plus (F_spring, Q, F_stop)."""
    cur = min(max(current, 0.0), p[P_IMAX])
    f_m = p[P_KI] * cur
    dv_v = (f_m - flow_force(y_v, p_a, p) - p[P_BV] * v_v - p[P_KV] * y_v - p[P_FKO]) / p[P_MV]
    q = valve_flow(y_v, p_a, p)
    vol = p[P_AP] * max(x_c, 0.0) + p[P_VT]
    dp_a = bulk_modulus(p_a, p) / vol * (q - p[P_AP] * v_c)
    f_spr = release_load(x_c, p)
    f_stop = end_stop_force(x_c, v_c, p)
    dv_c = (p[P_AP] * p_a - f_spr - p[P_BP] * v_c + f_stop) / p[P_MP]
    return v_c, dv_c, dp_a, v_v, dv_v, f_spr, q, f_stop


@jit
def actuator_rhs(x_c, v_c, p_a, y_v, v_v, current, p, dx, aux, i0):
    """Derivatives of (x_c, v_c, p_a, y_v, v_v) into dx[i0:i0+5] and (F_spring, Q, F_stop) into aux."""
    d0, d1, d2, d3, d4, f_spr, q, f_stop = actuator_derivs(x_c, v_c, p_a, y_v, v_v, current, p)
    dx[i0] = d0
    dx[i0 + 1] = d1
    dx[i0 + 2] = d2
    dx[i0 + 3] = d3
    dx[i0 + 4] = d4
    aux[A_FSPR] = f_spr
    aux[A_Q] = q
    aux[A_FSTOP] = f_stop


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
