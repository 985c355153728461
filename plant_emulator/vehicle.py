"""Vehicle load at the wheels T_L(omega_w): rolling resistance, aerodynamic drag, grade; driveline loss."""

from __future__ import annotations

from .jit import jit
from .param_array import P_CDA, P_ETA, P_GRADEF, P_RHO_A, P_ROLL, P_RW, P_W_EPS_W


@jit
def road_load(omega_w, p):
    """T_L [N*m] = r_w [m g (f0 cos a sat(w/eps) + sin a) + 1/2 rho Cd A v|v|] (rolling resistance
    regularised in a small speed band so a standing car stays put instead of chattering)."""
    rw = p[P_RW]
    v = rw * omega_w
    s = omega_w / p[P_W_EPS_W]
    s = min(max(s, -1.0), 1.0)
    f_aero = 0.5 * p[P_RHO_A] * p[P_CDA] * v * abs(v)
    return rw * (p[P_ROLL] * s + p[P_GRADEF] + f_aero)


@jit
def loss_torque(t_shaft, omega_w, p):
    """Driveline efficiency loss at the wheels [N*m]: (1 - eta)|T_shaft| opposing the motion."""
    s = omega_w / p[P_W_EPS_W]
    s = min(max(s, -1.0), 1.0)
    return (1.0 - p[P_ETA]) * abs(t_shaft) * s
