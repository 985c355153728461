"""Engine: published full-load figures, saturation, torque lag, idle governor, stall."""

from __future__ import annotations

import math

import pytest

from plant_emulator.engine import drag_torque, full_load_torque
from plant_emulator.param_array import pack
from tests.plant.plant_helpers import drive, make_plant

RPM = math.pi / 30.0


def test_published_full_load_figures(params):
    p = pack(params)
    assert full_load_torque(3500 * RPM, p) == pytest.approx(221.0)  # 221 N*m at 3500 rpm
    peak_power = max(full_load_torque(w, p) * w for w in [k * 0.5 for k in range(100, 1500)])
    assert peak_power == pytest.approx(125e3, rel=0.01)  # 125 kW (at an assumed 6000 rpm)
    assert drag_torque(800 * RPM, p) < 0.0


@pytest.mark.parametrize("request_nm, expect", [(1000.0, "max"), (-1000.0, "min"), (50.0, "req")])
def test_request_saturates_to_what_the_engine_can_give(params, request_nm, expect):
    pl = make_plant(gear=0, we0=300.0)
    drive(pl, 0.3, 1.6, request_nm, 0)  # neutral, clutch open: engine alone
    tr = pl.truth()
    want = {"max": tr["T_e_max"], "min": tr["T_e_min"], "req": 50.0}[expect]
    assert tr["T_e"] == pytest.approx(want, rel=1e-3)
    # eq. (12): the free engine accelerates with Je w' = Te
    rec = []
    drive(pl, 0.002, 1.6, request_nm, 0, record=rec)
    dw = (rec[1]["omega_e"] - rec[0]["omega_e"]) / 0.001
    assert dw == pytest.approx(rec[1]["T_e"] / params.engine.j_e_kgm2, rel=0.02)


def test_first_order_torque_lag(params):
    tau = params.engine.torque_lag_s
    assert tau > 0
    pl = make_plant(gear=0, we0=300.0)
    rec = []
    drive(pl, 3 * tau, 1.6, 100.0, 0, record=rec)
    t_63 = next(r["t"] for r in rec if r["T_e"] >= 63.2)
    assert t_63 == pytest.approx(tau, abs=1.5e-3)
    ideal = params.replace(engine__torque_lag_s=0.0)
    pl0 = make_plant(gear=0, we0=300.0, params=ideal)
    drive(pl0, 0.001, 1.6, 100.0, 0)
    assert pl0.truth()["T_e"] == pytest.approx(100.0)  # tau = 0: the paper's ideal Te = Te_ref


def test_idle_governor_holds_idle_and_can_be_switched_off(params):
    pl = make_plant(gear=0, we0=60.0)
    drive(pl, 2.0, 1.6, 0.0, 0)
    assert pl.truth()["omega_e"] == pytest.approx(params.engine.idle_speed_rad_s, abs=0.5)
    off = params.replace(engine__idle_governor=False)
    pl = make_plant(gear=0, we0=60.0, params=off)
    drive(pl, 2.0, 1.6, 0.0, 0)
    assert pl.truth()["omega_e"] == pytest.approx(60.0, abs=0.5)  # request 0 N*m = hold speed


def test_stall_is_reported_and_engine_stays_stopped(params):
    pl = make_plant(gear=1, we0=params.engine.idle_speed_rad_s, xc0=0.010)  # standing, clutch dumped
    drive(pl, 1.0, 0.0, 0.0, 1)
    stalls = [e for e in pl.events if e.kind == "STALL"]
    assert len(stalls) == 1 and stalls[0].detail["omega_e"] < params.engine.stall_speed_rad_s
    assert not pl.truth()["engine_running"]
    drive(pl, 0.5, 1.6, 200.0, 1)  # asking for torque does not restart it
    tr = pl.truth()
    assert tr["T_e"] <= 0.0 and tr["omega_e"] < params.engine.stall_speed_rad_s
    assert len([e for e in pl.events if e.kind == "STALL"]) == 1
