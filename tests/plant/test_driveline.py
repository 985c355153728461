"""Driveline and vehicle: steady states in each gear, quasi-static acceleration, top speed, the
simplified model's power balance, synchronization (12)-(15) and gear changes."""

from __future__ import annotations

import numpy as np
import pytest

from hilbus.contract.signals import Synchro
from plant_emulator import load_params
from plant_emulator.driveline import simplified_rhs
from plant_emulator.vehicle import road_load
from tests.plant.plant_helpers import drive, make_plant


@pytest.mark.parametrize("gear", [1, 2, 3, 4, 5])
def test_engaged_steady_state_in_each_gear(params, gear):
    d, v, e = params.driveline, params.vehicle, params.engine
    i = d.total_ratio(gear)
    w_e0 = 2500 * np.pi / 30
    pl = make_plant(gear=gear, v0=w_e0 / i * v.wheel_radius_m, xc0=0.008)
    assert pl.truth()["mode"] == "engaged"
    te = 100.0
    drive(pl, 3.0, 0.0, te, gear)
    tr0 = pl.truth()
    drive(pl, 0.5, 0.0, te, gear)
    tr1 = pl.truth()
    assert not [ev for ev in pl.events if ev.kind in ("BREAKAWAY", "STALL")]
    # rigid kinematics once the shuffle has died out: engine speed = wheel speed * i_g * i_d
    assert tr1["omega_e"] == pytest.approx(tr1["omega_w"] * i, rel=2e-3)
    # quasi-static acceleration: Jw w' = eta*T_sh - T_L, T_sh = i (Te - J' i w'), J' = Je + Jc + Jeq
    jp = e.j_e_kgm2 + d.j_c_kgm2 + d.j_eq_kgm2(gear)
    ww = 0.5 * (tr0["omega_w"] + tr1["omega_w"])
    tl = float(road_load(ww, pl.p))
    eta = d.efficiency
    dw_expected = (eta * i * te - tl) / (v.j_w_kgm2 + eta * i * i * jp)
    dw_measured = (tr1["omega_w"] - tr0["omega_w"]) / 0.5
    assert dw_measured == pytest.approx(dw_expected, rel=0.02)


def test_top_speed_is_the_published_215_kmh(params):
    """params.md section 10 correction 5: driveline efficiency and Cd*A put v_max at ~215 km/h (5th, full load)."""
    acc = {}
    for kmh in (205.0, 225.0):
        pl = make_plant(gear=5, v0=kmh / 3.6, xc0=0.008)
        drive(pl, 2.0, 0.0, 1000.0, 5)
        acc[kmh] = pl.truth()["vehicle_accel"]
    assert acc[205.0] > 0.0 > acc[225.0]


def test_simplified_model_power_balance(params):
    """Eqs. (8)-(11): d/dt of kinetic + shaft energy = Te*we - Tc*(we - wc) - beta losses - T_L*ww."""
    d, e, v = params.driveline, params.engine, params.vehicle
    gear = 2
    i = d.total_ratio(gear)
    state = np.array([250.0, 180.0, 180.0 / i - 0.3, 0.02])
    te, tc, tl = 120.0, 90.0, 35.0
    dx = simplified_rhs(state, te, tc, gear, params, t_l=tl)
    we, wc, ww, dth = state
    jcm = d.j_c_kgm2 + d.j_eq_kgm2(gear)
    dE = e.j_e_kgm2 * we * dx[0] + jcm * wc * dx[1] + v.j_w_kgm2 * ww * dx[2] + d.k_tw_nm_rad * dth * dx[3]
    rel = wc / i - ww
    power = te * we - tc * (we - wc) - d.beta_tw_nms_rad * rel**2 - tl * ww
    assert dE == pytest.approx(power, rel=1e-12)
    dxe = simplified_rhs(state, te, tc, gear, params, t_l=tl, engaged=True)
    assert dxe[0] == dxe[1]


def _engaged_plant(gear=2, kmh=40.0):
    i = load_params().driveline.total_ratio(gear)
    return make_plant(gear=gear, v0=kmh / 3.6, xc0=0.008), i


def test_gear_out_refused_under_load_then_synchronized_gear_in(params):
    pl, i2 = _engaged_plant(2)
    drive(pl, 0.3, 0.0, 100.0, 2)
    drive(pl, 0.05, 0.0, 100.0, 3)  # ask for 3rd with the clutch closed and loaded
    assert pl.truth()["gear"] == 2
    assert [e.kind for e in pl.events] == ["GEAR_OUT_BLOCKED"]
    drive(pl, 0.15, params.actuator.current_max_a, 0.0, 3)  # open the clutch: gear comes out
    out = [e for e in pl.events if e.kind == "GEAR_OUT"]
    assert len(out) == 1 and out[0].detail["clutch_torque"] <= params.gearbox.gear_out_max_clutch_torque_nm
    assert pl.measurements().synchro == Synchro.NEUTRAL_IDLE  # no synchronizer torque yet
    tr = pl.truth()
    ww, wm = tr["omega_w"], tr["omega_m"]
    i3 = params.driveline.total_ratio(3)
    assert wm > ww * i3 + 20.0
    rec = []
    t0 = pl.t
    drive(pl, 0.002, params.actuator.current_max_a, 0.0, 3, synchro=1000.0, record=rec)
    assert rec[-1]["T_s"] == pytest.approx(params.gearbox.synchro_max_torque_nm)  # saturated, opposing dw > 0
    assert pl.measurements().synchro == Synchro.SYNCHRONIZING
    while pl.truth()["gear"] == 0:
        drive(pl, 0.001, params.actuator.current_max_a, 0.0, 3, synchro=1000.0)
        assert pl.t < t0 + 0.5
    # eq. (14): on average (the open clutch disc rides along on the damper) (Jeq + Jc) wm' = -Ts
    gin = [e for e in pl.events if e.kind == "GEAR_IN"][0]
    jj = params.driveline.j_eq_kgm2(3) + params.driveline.j_c_kgm2
    t_sync = (wm - gin.detail["omega_target"]) * jj / params.gearbox.synchro_max_torque_nm
    assert gin.t - t0 == pytest.approx(t_sync, rel=0.15)
    gin = [e for e in pl.events if e.kind == "GEAR_IN"]
    assert len(gin) == 1 and gin[0].detail["gear"] == 3
    assert abs(gin[0].detail["speed_mismatch"]) <= params.gearbox.synchro_tolerance_rad_s + 1e-9
    tr = pl.truth()
    assert tr["gear"] == 3
    assert gin[0].detail["omega_target"] == pytest.approx(ww * i3, rel=1e-12)  # wheel speed held (paper II-A)
    assert tr["omega_m"] == pytest.approx(tr["omega_w"] * i3, rel=1e-2)  # through the compliant half-shafts
    assert pl.measurements().synchro == Synchro.IN_GEAR


def test_neutral_request(params):
    pl, _ = _engaged_plant(2)
    drive(pl, 0.1, params.actuator.current_max_a, 0.0, 0)
    tr = pl.truth()
    assert tr["gear"] == 0 and tr["target_gear"] == 0 and tr["mode"] == "neutral-sync"
    assert pl.measurements().synchro == Synchro.IN_GEAR  # neutral engaged
    assert tr["T_s"] == 0.0
