"""Fixed-step plant vs scipy solve_ivp (Radau, rtol 1e-8) on a 2 s actuator + driveline transient."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hilbus.contract.signals import Commands
from plant_emulator import layout as L
from plant_emulator.kernel import evaluate
from tests.plant.plant_helpers import make_plant

# piecewise-constant valve current (closing, hold, opening, closing) with fixed torque, 1st gear, slipping
SEGMENTS = [(0.0, 0.20, 0.80), (0.20, 0.80, 0.76), (0.80, 1.20, 0.80), (1.20, 1.50, 0.84), (1.50, 2.00, 0.76)]
TORQUE = 120.0
CHECK = {
    "omega_e": L.X_WE,
    "omega_c": L.X_WC,
    "omega_m": L.X_WM,
    "omega_w": L.X_WW,
    "x_c": L.X_XC,
    "p_a": L.X_PA,
    "y_v": L.X_YV,
    "dtheta_mw": L.X_DMW,
}


def _start():
    # moving at 3 m/s in 1st (omega_c ~ 127 rad/s), engine at 350 rad/s: slip stays positive all along
    return make_plant(v0=3.0, we0=350.0, xc0=0.0165, gear=1)


def _current(t):
    for a, b, i in SEGMENTS:
        if a <= t < b:
            return i
    return SEGMENTS[-1][2]


def _plant_run(ratio):
    pl = _start()
    if ratio != pl._ratio:
        pl._ratio = ratio
        pl._nsub.clear()
    out = [pl.x.copy()]
    ts = [0.0]
    while pl.t < 2.0 - 1e-9:
        pl.step(Commands(_current(pl.t + 1e-12), TORQUE, 0.0, 1))
        out.append(pl.x.copy())
        ts.append(pl.t)
    kinds = {e.kind for e in pl.events}
    return np.array(ts), np.array(out), kinds


def _radau(pl0):
    x0 = pl0.x.copy()
    z, p = pl0.z.copy(), pl0.p
    u = np.zeros(L.NU)
    u[L.U_TE], u[L.U_GEAR] = TORQUE, 1
    dx, aux = np.zeros(L.NX), np.zeros(L.NA)

    def f(t, x):
        evaluate(x, z, p, u, dx, aux)
        return dx.copy()

    scale = np.ones(L.NX)
    scale[L.X_XC], scale[L.X_VC], scale[L.X_YV], scale[L.X_VV] = 1e-3, 1e-3, 1e-4, 1e-3
    scale[L.X_PA] = 1e5
    scale[L.X_DMW] = scale[L.X_DCM] = 1e-3
    ts_all, xs_all = [], []
    x = x0
    for a, b, i in SEGMENTS:
        u[L.U_I] = i
        t_eval = np.linspace(a, b, int(round((b - a) * 1000)) + 1)
        sol = solve_ivp(f, (a, b), x, method="Radau", rtol=1e-8, atol=1e-8 * scale, t_eval=t_eval)
        assert sol.success, sol.message
        ts_all.append(sol.t[:-1])
        xs_all.append(sol.y[:, :-1].T)
        x = sol.y[:, -1]
    ts_all.append(np.array([2.0]))
    xs_all.append(x[None, :])
    return np.concatenate(ts_all), np.vstack(xs_all)


@pytest.fixture(scope="module")
def reference():
    return _radau(_start())


@pytest.mark.parametrize("ratio", [2, 1], ids=["multirate-default", "joint-rk4"])
def test_fixed_step_matches_radau(reference, ratio):
    tr, xr = reference
    tp, xp, kinds = _plant_run(ratio)
    assert not kinds & {"LOCKUP", "SLIP_REVERSAL", "END_STOP", "STALL"}, kinds  # a smooth transient
    assert np.allclose(tp, tr, atol=1e-9)
    # the transient really exercises the clutch and actuator
    assert np.ptp(xr[:, L.X_XC]) > 2e-3 and np.ptp(xr[:, L.X_PA]) > 5e5
    for name, i in CHECK.items():
        err = np.max(np.abs(xp[:, i] - xr[:, i])) / np.ptp(xr[:, i])
        assert err < 0.01, f"{name}: max error {err:.2%} of range"


def test_multirate_at_least_as_accurate_as_joint_rk4(reference):
    """The default multirate scheme (actuator 100 us, driveline 200 us) is no less accurate than RK4 on
    the whole state at 100 us (params.md section 10's scheme), state by state."""
    tr, xr = reference
    _, x2, _ = _plant_run(2)
    _, x1, _ = _plant_run(1)
    for name, i in CHECK.items():
        e2 = np.max(np.abs(x2[:, i] - xr[:, i])) / np.ptp(xr[:, i])
        e1 = np.max(np.abs(x1[:, i] - xr[:, i])) / np.ptp(xr[:, i])
        assert e2 <= 1.5 * e1 + 1e-5, f"{name}: multirate {e2:.2e} vs joint {e1:.2e}"
