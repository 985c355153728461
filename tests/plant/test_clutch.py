"""Dry clutch characteristics (Fig. 2), inverse, and the diaphragm release load (params.md section 10)."""

from __future__ import annotations

import numpy as np
import pytest

from plant_emulator import clutch
from plant_emulator.clutch import release_load
from plant_emulator.param_array import pack


def test_three_curves_kiss_points_and_capacity(params):
    c = clutch.characteristics(params)
    assert set(c) == {"new", "medium", "high"}
    # new clutch: kiss ~16 mm, full torque ~9 mm (seed Fig. 1 data span 9-16 mm); wear moves to smaller x_c
    assert c["new"].x_kiss_m == pytest.approx(0.016) and c["new"].x_full_m == pytest.approx(0.009)
    assert c["new"].x_kiss_m > c["medium"].x_kiss_m > c["high"].x_kiss_m
    for cur in c.values():
        assert cur.torque(cur.x_kiss_m + 1e-4) == 0.0  # open beyond the kiss point
        assert cur.torque(cur.x_full_m - 1e-4) == pytest.approx(cur.t_max_nm)  # fully closed
        assert cur.t_max_nm > 221.0  # holds the engine's peak torque statically


def test_monotone_smooth_and_fig1_point(params):
    cur = clutch.curve("new", params)
    x = np.linspace(0.005, 0.022, 3401)
    t = cur.torque(x)
    assert np.all(np.diff(t) <= 1e-12)  # x_c increasing = opening: torque never increases
    slope = np.diff(t) / np.diff(x)
    assert np.max(np.abs(np.diff(slope))) < 0.01 * np.max(np.abs(slope))  # no kinks (C1)
    assert 235.0 < cur.torque(0.011) < 265.0  # ~250 N*m at 11 mm (params section 7)


@pytest.mark.parametrize("wear", ["new", "medium", "high"])
def test_inverse_round_trip(params, wear):
    cur = clutch.curve(wear, params)
    tq = np.linspace(0.0, cur.t_max_nm, 101)
    x = cur.position(tq)
    assert np.allclose(cur.torque(x), tq, atol=1e-9)
    assert cur.position(-5.0) == pytest.approx(cur.x_kiss_m) and cur.position(1e4) == pytest.approx(cur.x_full_m)


def test_release_load_matches_diaphragm_balance(params):
    """params.md section 10 correction 1: F = [5300 - T_c/(2*0.30*0.0955)]/3.7 in the engagement zone,
    tabulated there as 17/96/298/574/875/1152/1354/1432 N at 9..16 mm; 1400/1330/1250 N at 18/20/22 mm."""
    p = pack(params, "new")
    expected = {9: 17, 10: 96, 11: 298, 12: 574, 13: 875, 14: 1152, 15: 1354, 16: 1432, 18: 1400, 20: 1330, 22: 1250}
    for mm, f in expected.items():
        assert release_load(mm * 1e-3, p) == pytest.approx(f, abs=4.0), mm


def test_engaged_rest_is_vented_equilibrium(params):
    """Correction 2: with no pressure the bearing rests at x_full - 1 mm (F_spring changes sign there)."""
    for wear in ("new", "medium", "high"):
        p = pack(params, wear)
        x_rest = params.clutch.curve(wear).x_full_m - params.clutch.rest_gap_m
        assert release_load(x_rest - 1e-4, p) < 0.0 < release_load(x_rest + 1e-4, p)


def test_wear_shift_sign_is_a_parameter(params):
    flipped = params.replace(clutch__wear_shift_sign=1.0)
    assert clutch.curve("high", flipped).x_kiss_m == pytest.approx(0.020)
    assert clutch.curve("high", params).x_kiss_m == pytest.approx(0.012)


def test_bad_wear_name_is_one_line_error(params):
    with pytest.raises(ValueError, match="unknown clutch wear"):
        clutch.curve("ancient", params)
