"""Dry clutch: the Fig. 2 characteristics T_c(x_c) for three wear states, their inverse, and the
diaphragm release load F_spring(x_c) seen by the actuator piston (eq. 19).

Convention (params.md section 3): x_c increasing = clutch OPENING, so T_c(x_c) decreases in x_c.
The characteristic is T_max * S((x_kiss - x_c)/(x_kiss - x_full)) with the smoothstep S(s) = 3s^2 - 2s^3
(C1, monotone, analytic inverse).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .jit import jit
from .param_array import P_DEG_DX, P_DEG_N, P_DEG_R, P_F_RES, P_KPRE, P_REL_GAIN, P_TMAX, P_XFULL, P_XKISS, P_XREST
from .param_file import load_params
from .params import PlantParams, WearCurve
from .table import interp_table_extended


@jit
def characteristic_torque(x_c, x_kiss, x_full, t_max):
    """Kinetic clutch torque T_c(x_c) >= 0 [N*m] (Fig. 2): 0 beyond the kiss point, t_max at full closure."""
    s = (x_kiss - x_c) / (x_kiss - x_full)
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return t_max
    return t_max * s * s * (3.0 - 2.0 * s)


@jit
def characteristic_position(t_c, x_kiss, x_full, t_max):
    """Inverse of :func:`characteristic_torque` on [0, t_max]: bearing position x_c [m] for a torque [N*m]."""
    if t_c <= 0.0:
        return x_kiss
    if t_c >= t_max:
        return x_full
    y = t_c / t_max
    s = 0.5 - math.sin(math.asin(1.0 - 2.0 * y) / 3.0)
    return x_kiss - s * (x_kiss - x_full)


@jit
def clutch_torque_p(x_c, p):
    """Characteristic torque of the packed (selected) wear curve [N*m]."""
    return characteristic_torque(x_c, p[P_XKISS], p[P_XFULL], p[P_TMAX])


@jit
def release_load(x_c, p):
    """Diaphragm release load F_spring(x_c) at the bearing [N] (params.md section 10, corrections 1-2).

    Engaging zone: diaphragm force balance F = F_res + (T_max - T_c)/(2 mu R_eff i_lever).
    Beyond the kiss point: the degressive Belleville curve (ratio table). Below x_full the load falls
    linearly to 0 at the engaged rest x_rest, and below that the bearing preload spring pushes the
    bearing onto the fingers (negative load), so the vented rest is an equilibrium.
    """
    x_kiss = p[P_XKISS]
    x_full = p[P_XFULL]
    f_kiss = p[P_F_RES] + p[P_TMAX] * p[P_REL_GAIN]
    if x_c >= x_kiss:
        return f_kiss * interp_table_extended(x_c - x_kiss, p, P_DEG_DX, P_DEG_R, int(p[P_DEG_N]))
    if x_c >= x_full:
        return p[P_F_RES] + (p[P_TMAX] - clutch_torque_p(x_c, p)) * p[P_REL_GAIN]
    x_rest = p[P_XREST]
    if x_c >= x_rest:
        return p[P_F_RES] * (x_c - x_rest) / (x_full - x_rest)
    return p[P_KPRE] * (x_c - x_rest)


@dataclass(frozen=True, slots=True)
class ClutchCurve(WearCurve):
    """One Fig. 2 characteristic: kiss point and full-torque position [m], full torque [N*m], and T_c(x_c)."""

    def torque(self, x_c: float | np.ndarray) -> float | np.ndarray:
        """T_c(x_c) [N*m] for a position [m] (scalar or array)."""
        return _vec_torque(x_c, self.x_kiss_m, self.x_full_m, self.t_max_nm)

    def position(self, t_c: float | np.ndarray) -> float | np.ndarray:
        """Inverse characteristic x_c(T_c) [m], clamped to [x_full, x_kiss]."""
        return _vec_position(t_c, self.x_kiss_m, self.x_full_m, self.t_max_nm)


def _vec_torque(x: float | np.ndarray, xk: float, xf: float, tm: float) -> float | np.ndarray:
    if np.ndim(x) == 0:
        return float(characteristic_torque(float(x), xk, xf, tm))
    return np.array([characteristic_torque(float(v), xk, xf, tm) for v in np.ravel(x)]).reshape(np.shape(x))


def _vec_position(t: float | np.ndarray, xk: float, xf: float, tm: float) -> float | np.ndarray:
    if np.ndim(t) == 0:
        return float(characteristic_position(float(t), xk, xf, tm))
    return np.array([characteristic_position(float(v), xk, xf, tm) for v in np.ravel(t)]).reshape(np.shape(t))


def characteristics(params: PlantParams | None = None) -> dict[str, ClutchCurve]:
    """The three Fig. 2 curves ("new", "medium", "high") from the shipped (or given) parameters."""
    if params is None:
        params = load_params()
    return {name: curve(name, params) for name in params.clutch.wear_names()}


def curve(wear: str = "new", params: PlantParams | None = None) -> ClutchCurve:
    """One characteristic by wear name ("new", "medium", "high"); ValueError for another name."""
    if params is None:
        params = load_params()
    return ClutchCurve(**asdict(params.clutch.curve(wear)))
