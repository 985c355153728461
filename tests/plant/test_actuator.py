"""Electro-hydraulic actuator, eqs. (16)-(19): held-current steady state vs an independently solved
spring/pressure balance, end stops, and the current convention (I > null opens, I = 0 closes)."""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq

from hilbus.contract.signals import Commands
from plant_emulator import clutch
from plant_emulator.actuator import end_stop_force
from plant_emulator.param_array import pack
from tests.plant.plant_helpers import drive, make_plant


def _g(dp, dp_tr):
    return dp / (dp * dp + dp_tr * dp_tr) ** 0.25


def _balance(current, params, wear="new"):
    """Steady state written from the paper's equations: spool force balance (16) with the flow force (17),
    zero net flow (18) and the piston balance Ap p_A = F_spring(x_c) (19) with the section 10 release load."""
    a, c = params.actuator, params.clutch
    cq = a.discharge_coefficient * a.port_width_m * math.sqrt(2.0 / a.oil_density_kg_m3)
    pl, pt, d, ymax = a.line_pressure_pa, a.tank_pressure_pa, a.underlap_m, a.port_opening_max_m

    def flow(y, pa):
        y = min(max(y, -ymax), ymax)
        dp_tr = a.laminar_transition_pa
        q = cq * (max(y + d, 0.0) * _g(pl - pa, dp_tr) - max(d - y, 0.0) * _g(pa - pt, dp_tr))
        return q + a.leakage_m3_s_pa * ((pl - pa) - (pa - pt))

    def pa_of(y):
        return brentq(lambda pa: flow(y, pa), pt - 1e5, pl + 1e5, xtol=1e-6)

    def spool(y):
        pa = pa_of(y)
        yo = min(max(y, -ymax), ymax)
        dp = pl - pa if yo >= 0 else pa - pt
        theta = 0.3663 + 0.8373 * (1.0 - math.exp(-abs(yo) / (1.848 * a.radial_clearance_m)))
        f_oil = a.discharge_coefficient * a.velocity_coefficient * a.port_width_m * yo * dp * math.cos(theta)
        return a.solenoid_gain_n_a * current - a.spool_preload_n - a.spool_spring_n_m * y - f_oil

    y = brentq(spool, -2 * ymax, 2 * ymax, xtol=1e-12)
    pa = pa_of(y)
    cur = clutch.curve(wear, params)
    gain = 1.0 / (2 * c.mu * c.r_eff_m * c.lever_ratio)
    x_rest = cur.x_full_m - c.rest_gap_m

    def f_spring(x):
        if x >= cur.x_kiss_m:
            raise AssertionError("balance beyond the kiss point not used here")
        if x >= cur.x_full_m:
            return c.release_load_at_full_n + (cur.t_max_nm - cur.torque(x)) * gain
        if x >= x_rest:
            return c.release_load_at_full_n * (x - x_rest) / c.rest_gap_m
        return c.preload_rate_n_m * (x - x_rest)

    x = brentq(lambda x: f_spring(x) - a.piston_area_m2 * pa, 0.0, cur.x_kiss_m - 1e-9, xtol=1e-10)
    return x, pa, y


@pytest.mark.parametrize("current", [0.0, 0.785, 0.79, 0.795, 0.80])
def test_held_current_steady_position_matches_balance(params, current):
    x_exp, pa_exp, y_exp = _balance(current, params)
    pl = make_plant(gear=0, xc0=0.0150)
    drive(pl, 8.0, current, 0.0, 0)
    tr = pl.truth()
    assert tr["x_c"] == pytest.approx(x_exp, abs=2e-5)  # 20 um
    assert tr["p_a"] == pytest.approx(pa_exp, abs=2e3)  # 0.02 bar
    assert tr["y_v"] == pytest.approx(y_exp, abs=2e-7)
    assert abs(tr["v_c"]) < 1e-4


def test_zero_current_closes_clutch_to_rest(params):
    pl = make_plant(gear=0, xc0=0.020)
    drive(pl, 1.0, 0.0, 0.0, 0)
    cur = params.clutch.curve("new")
    # at the rest: leakage across the covered L land leaves a few hundredths of a bar, i.e. < 0.1 mm
    assert pl.truth()["x_c"] == pytest.approx(cur.x_full_m - params.clutch.rest_gap_m, abs=1e-4)
    assert pl.truth()["T_c_char"] == pytest.approx(cur.t_max_nm)  # fully closed
    assert pl.truth()["p_a"] < 0.2e5


def test_full_current_opens_to_end_stop(params):
    pl = make_plant(gear=0, xc0=0.009)
    drive(pl, 0.5, params.actuator.current_max_a, 0.0, 0)
    stops = [e for e in pl.events if e.kind == "END_STOP"]
    assert len(stops) == 1 and stops[0].detail["side"] == "open"
    tr = pl.truth()
    a = params.actuator
    # settled on the penalty stop: (A_p p_L - F_spring)/k_stop of penetration, pressure -> line
    pen = (a.piston_area_m2 * tr["p_a"] - tr["F_spring"]) / a.stop_stiffness_n_m
    assert tr["x_c"] == pytest.approx(a.stroke_max_m + pen, abs=2e-6)
    assert 0.0 < pen < 5e-4
    assert tr["p_a"] == pytest.approx(a.line_pressure_pa, rel=0.02)
    assert tr["T_c_char"] == 0.0  # fully open
    # opening from engaged rest past the kiss point takes tens of ms (params section 10: 64 ms at 2e4 N/m)
    t_kiss = _time_to(params, 0.016, params.actuator.current_max_a, 0.008)
    assert 0.03 < t_kiss < 0.12


def _time_to(params, x_target, current, x0):
    pl = make_plant(gear=0, xc0=x0)
    while pl.truth()["x_c"] < x_target:
        pl.step(Commands(current, 0.0, 0.0, 0))
        assert pl.t < 1.0
    return pl.t


def test_closed_end_stop_force_pushes_only(params):
    p = pack(params, "new")
    assert end_stop_force(-1e-4, 0.0, p) == pytest.approx(params.actuator.stop_stiffness_n_m * 1e-4)
    assert end_stop_force(-1e-4, 10.0, p) == 0.0  # moving out fast: no sticky pull
    assert end_stop_force(0.01, -1.0, p) == 0.0  # free travel: no force
    assert end_stop_force(0.0251, 0.0, p) < 0.0
