"""Driveline of section II-A: clutch damper (piecewise-linear k_cm), gear ratios, equivalent inertia,
and the simplified models (8)-(11) the controller design uses.

The full hybrid right-hand side (slipping (1)-(6), engaged (7)+(3)-(6), synchronization (12)-(15)) is
assembled in :mod:`plant_emulator.rhs`; :mod:`plant_emulator.kernel` switches between the configurations
as events.
"""

from __future__ import annotations

import numpy as np

from .jit import jit, jit_inline
from .layout import Z_GEAR, Z_TARGET
from .param_array import P_DA, P_DB, P_ITOT, P_JEQ, P_JM, P_K1, P_K2, P_K3, pack
from .params import PlantParams
from .vehicle import road_load


@jit
def damper_torque(dtheta, p):
    """Clutch-damper spring torque k_cm(dtheta)*dtheta [N*m]: pre-stage, main stage and stop stage."""
    a = p[P_DA]
    b = p[P_DB]
    s = abs(dtheta)
    if s <= a:
        t = p[P_K1] * s
    elif s <= b:
        t = p[P_K1] * a + p[P_K2] * (s - a)
    else:
        t = p[P_K1] * a + p[P_K2] * (b - a) + p[P_K3] * (s - b)
    return t if dtheta >= 0.0 else -t


@jit
def damper_energy(dtheta, p):
    """Potential energy stored in the clutch damper [J] (integral of :func:`damper_torque`)."""
    a = p[P_DA]
    b = p[P_DB]
    s = abs(dtheta)
    k1 = p[P_K1]
    k2 = p[P_K2]
    if s <= a:
        return 0.5 * k1 * s * s
    e = 0.5 * k1 * a * a
    if s <= b:
        return e + k1 * a * (s - a) + 0.5 * k2 * (s - a) ** 2
    e += k1 * a * (b - a) + 0.5 * k2 * (b - a) ** 2
    t_b = k1 * a + k2 * (b - a)
    return e + t_b * (s - b) + 0.5 * p[P_K3] * (s - b) ** 2


@jit
def total_ratio(gear, p):
    """i_g(gear) * i_d [-] for gear 1..5 (precomputed at pack time)."""
    return p[P_ITOT + gear - 1]


@jit
def equivalent_inertia(gear, p):
    """J_eq(i_g, i_d) = J_m + (J_s1 + J_s2 + J_t/i_d^2)/i_g^2 [kg m^2] (after eq. 6); J_m alone in neutral."""
    if gear <= 0:
        return p[P_JM]
    return p[P_JEQ + gear - 1]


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


def simplified_rhs(
    state: np.ndarray | tuple[float, ...],
    t_e: float,
    t_c: float,
    gear: int,
    params: PlantParams,
    t_l: float | None = None,
    engaged: bool = False,
) -> np.ndarray:
    """Right-hand side of the simplified driveline, eqs. (8)-(11) (rigid mainshaft, omega_c = omega_m).

    state = (omega_e, omega_c, omega_w, dtheta_cw) [rad/s, rad/s, rad/s, rad]; t_e engine torque, t_c
    clutch torque [N*m]; t_l road load at the wheels [N*m] (default: the vehicle model's T_L(omega_w)).
    ``engaged=True`` gives the engaged form ((8)+(9) with omega_e = omega_c; t_c is then ignored).
    Returns d/dt of the state.
    """
    p = pack(params)
    w_e, w_c, w_w, dth = (float(v) for v in state)
    d = params.driveline
    i = float(total_ratio(gear, p))
    jeq = float(equivalent_inertia(gear, p))
    j_e = params.engine.j_e_kgm2
    j_c = d.j_c_kgm2
    k, b = d.k_tw_nm_rad, d.beta_tw_nms_rad
    j_w = params.vehicle.j_w_kgm2
    if t_l is None:
        t_l = float(road_load(w_w, p))
    t_sh = k * dth + b * (w_c / i - w_w)
    if engaged:
        dw = (t_e - t_sh / i) / (j_e + j_c + jeq)
        dw_e = dw_c = dw
    else:
        dw_e = (t_e - t_c) / j_e
        dw_c = (t_c - t_sh / i) / (j_c + jeq)
    dw_w = (t_sh - t_l) / j_w
    return np.array([dw_e, dw_c, dw_w, w_c / i - w_w])
