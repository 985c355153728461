"""Edge cases: clutch fully open / fully closed, engine braking (negative slip), lock-up detail
(slip acceleration from the model's derivatives), no chattering at lock-up, pedal 0 and 100 %."""

from __future__ import annotations

import numpy as np
import pytest

from hilbus.contract.signals import Commands
from plant_emulator import Plant, clutch
from plant_emulator import layout as L
from tests.plant.plant_helpers import as_array, drive, make_plant, make_scenario


def test_fully_open_clutch_transmits_nothing(params):
    pl = make_plant(gear=1, v0=5.0, we0=300.0, xc0=0.020)
    rec = []
    drive(pl, 0.5, 1.6, 50.0, 1, record=rec)
    assert max(abs(r["T_c"]) for r in rec) == 0.0
    assert rec[-1]["vehicle_accel"] < 0.0  # coasting on the road load alone


def test_fully_closed_clutch_locks_and_holds_full_load(params):
    pl = make_plant(gear=3, v0=15.0, xc0=0.008)
    for k in range(1000):  # 100 % pedal, torque request rate-limited to 1500 N*m/s (params.md 10, corr. 6)
        pl.step(Commands(0.0, min(1500.0 * k * 1e-3, 1000.0), 0.0, 3))
    tr = pl.truth()
    assert tr["mode"] == "engaged" and tr["T_c_capacity"] == pytest.approx(300.0)
    assert tr["T_e"] == pytest.approx(tr["T_e_max"], rel=1e-3)
    assert not [e for e in pl.events if e.kind == "BREAKAWAY"]


def test_full_throttle_step_overloads_the_clutch(params):
    """params.md section 10 correction 6: a full-load step in 3rd asks ~1.4 Te of friction torque; even
    the new clutch (300 N*m) lets go, and the plant reports it rather than hiding it."""
    pl = make_plant(gear=3, v0=15.0, xc0=0.008)
    drive(pl, 0.5, 0.0, 1000.0, 3)
    assert "BREAKAWAY" in [e.kind for e in pl.events]


def test_capacity_exceeded_breaks_away_without_chatter(params):
    """A high-wear clutch half open cannot hold full load: it breaks away once and keeps slipping."""
    cur = clutch.curve("high", params)
    pl = make_plant(clutch="high", gear=2, v0=10.0, xc0=cur.position(150.0))
    assert pl.truth()["mode"] == "engaged"
    pl.x[L.X_PA] = 0.0
    # hold the bearing where the capacity is ~150 N*m by freezing the actuator input at its null
    rec = []
    for _ in range(400):
        pl.x[L.X_XC], pl.x[L.X_VC] = cur.position(150.0), 0.0
        pl.step(Commands(0.8, 1000.0, 0.0, 2))
        rec.append(pl.truth())
    kinds = [e.kind for e in pl.events]
    # at most a brief stick during the first damper swing, then it slips for good
    assert kinds[0] == "BREAKAWAY" and len(kinds) <= 3 and kinds[-1] == "BREAKAWAY"
    assert pl.events[-1].t < 0.1
    assert all(r["mode"] == "slipping" for r in rec[100:])
    assert rec[-1]["omega_sl"] > 50.0 and rec[-1]["T_c"] == pytest.approx(150.0, rel=0.01)


def test_engine_braking_negative_slip(params):
    """Engine slower than the clutch disc: T_c < 0 drives the engine from the wheels; the dissipation
    w_sl*T_c stays positive; lock-up from below."""
    i = params.driveline.total_ratio(3)
    pl = make_plant(gear=3, v0=15.0, xc0=0.0145)
    w_c = pl.truth()["omega_c"]
    pl.x[L.X_WE] = w_c - 80.0
    pl.z[L.Z_LOCKED] = 0
    pl.z[L.Z_SLIPDIR] = -1
    rec = []
    drive(pl, 0.15, 0.8, -1000.0, 3, record=rec)
    assert all(r["T_c"] < 0.0 for r in rec) and all(r["omega_sl"] < 0.0 for r in rec)
    assert rec[-1]["T_e"] == pytest.approx(rec[-1]["T_e_min"], rel=0.01)  # closed throttle drag
    assert rec[-1]["dissipated"] > 0.0
    drive(pl, 2.0, 0.0, -1000.0, 3, record=rec)
    lock = [e for e in pl.events if e.kind == "LOCKUP"]
    assert lock and lock[0].detail["slip_before"] <= 0.0
    late = rec[-200:]
    assert all(r["mode"] == "engaged" for r in late)
    assert np.mean([r["vehicle_accel"] for r in late]) < -0.3  # engine braking, more than road load alone
    assert late[-1]["omega_e"] == pytest.approx(late[-1]["omega_w"] * i, rel=0.01)


# a 1st-gear launch: slipping, clutch at the kiss point, closing at a fixed solenoid current
LAUNCH = {"gear": 1, "v0": 2.0, "we0": 250.0, "xc0": 0.0165}
LAUNCH_CMD = (0.775, 40.0, 1)  # (solenoid current A, engine torque request N*m, gear)


def test_lockup_reports_true_slip_acceleration(params):
    pl = make_plant(**LAUNCH)
    rec = []
    drive(pl, 1.5, LAUNCH_CMD[0], LAUNCH_CMD[1], LAUNCH_CMD[2], record=rec)
    lock = [e for e in pl.events if e.kind == "LOCKUP"]
    assert len(lock) == 1, [e.kind for e in pl.events]
    ev = lock[0]
    before = [r for r in rec if r["t"] < ev.t - 1e-9][-8:]
    t = as_array(before, "t")
    sl = as_array(before, "omega_sl")
    fit = np.polyfit(t - ev.t, sl, 2)  # the sampled slip just before lock-up, extrapolated to t_lock
    assert ev.detail["slip_accel_before"] == pytest.approx(fit[1], rel=0.1, abs=2.0)
    assert abs(ev.detail["slip_accel_before"]) > 20.0
    after = [r for r in rec if r["t"] > ev.t]
    assert all(r["mode"] == "engaged" for r in after)  # no chattering
    assert abs(ev.detail["slip_before"]) < params.clutch.lock_band_rad_s


def test_clutch_acceleration_jump_at_lockup_follows_eq_21(params):
    """Eq. (21): w_c'(t+) - w_c'(t-) = Je/(Je+Jc) * w_sl'(t-), measured on the trajectory alone.

    The launch is re-run to ~1 ms before its lock-up, then stepped at 10 us (driveline step 10 us): the
    one-sided derivatives at the LOCKUP time come from quadratic fits to the sampled omega_c and omega_sl
    over 200 us on each side, nothing from the kernel or the event's formula. Tolerance 0.5 %: the fits
    agree with the model's derivatives to ~0.03 % (their residual over 200 us, and w_c'' ~ 3e4 rad/s^3
    moves w_c' by ~0.3 rad/s^2 = 0.04 % per 10 us of uncertainty in t_lock); a wrong engaged inertia
    (Je instead of Je + Jc, i.e. Jc/Je = 7.5 %) would miss by ~6 %."""
    je, jc = params.engine.j_e_kgm2, params.driveline.j_c_kgm2
    current, torque, gear = LAUNCH_CMD
    pl = make_plant(**LAUNCH)
    drive(pl, 1.5, current, torque, gear)
    t_coarse = next(e.t for e in pl.events if e.kind == "LOCKUP")

    pl = make_plant(**LAUNCH)
    drive(pl, (int(t_coarse / 1e-3) - 1) * 1e-3, current, torque, gear)
    assert pl.truth()["mode"] == "slipping"
    n_before = len(pl.events)
    rec = [pl.truth()]
    drive(pl, 4e-3, current, torque, gear, dt=1e-5, record=rec)
    fine = pl.events[n_before:]
    assert [e.kind for e in fine] == ["LOCKUP"], [e.kind for e in fine]  # and no break-away after it
    ev = fine[0]
    before = [r for r in rec if r["t"] < ev.t - 1e-12]
    after = [r for r in rec if r["t"] >= ev.t - 1e-12]
    assert all(r["mode"] == "slipping" for r in before) and all(r["mode"] == "engaged" for r in after)
    before, after = before[-20:], after[:20]
    assert len(after) == 20 and after[0]["t"] - before[-1]["t"] < 1.5e-5

    def slope_at_lockup(rows, key):
        return np.polyfit(as_array(rows, "t") - ev.t, as_array(rows, key), 2)[1]

    slip_acc = slope_at_lockup(before, "omega_sl")
    jump = slope_at_lockup(after, "omega_c") - slope_at_lockup(before, "omega_c")
    assert abs(slip_acc) > 100.0  # a hard lock-up, so the jump is well above the fit noise
    assert jump == pytest.approx(je / (je + jc) * slip_acc, rel=5e-3)  # eq. (21)
    # and the event reports what the trajectory shows
    assert ev.detail["slip_accel_before"] == pytest.approx(slip_acc, rel=5e-3)
    assert ev.detail["clutch_accel_jump"] == pytest.approx(jump, rel=5e-3)


def test_pedal_zero_and_full(params):
    sc = make_scenario(duration=2.0)
    sc = type(sc)(
        name="p", duration_s=2.0, pedal_time_s=(0.0, 1.0, 1.5), pedal_value=(0.0, 0.0, 1.2), initial=sc.initial
    )
    pl = Plant.create(scenario=sc)
    assert pl.measurements().pedal == 0.0
    for _ in range(1600):
        pl.step(Commands(1.6, 0.0, 0.0, 1))
    assert pl.measurements().pedal == 1.0  # clamped to 100 %
    assert pl.truth()["pedal"] == 1.0
