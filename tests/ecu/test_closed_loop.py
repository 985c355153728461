"""Closed loop ECU + plant (in process, 1 ms): Fig. 5 phase order, Table I targets, kiss learning, robustness.

KPIs come from the plant's true states (plant_emulator.kpi); the ECU sees only Measurements.
"""

import itertools
import math

import numpy as np
import pytest

from amt_hil.closed_loop import run_closed_loop
from ecu import load_calibration
from hilbus.contract.signals import Phase
from plant_emulator.kpi import PAPER_TABLE_I

SHIFTS = ["N-1", "1-2", "2-3", "3-4", "4-5"]
#: m/s^3, peak |da/dt| after lock-up: a quarter of the ~10 m/s^3 comfort limit, the margin this bench keeps
#: (the engaged torque-rate limit alone allows about 5 m/s^3 per gear, calibration [engine].engaged_torque_rate)
JERK_COMFORT = 2.5


@pytest.fixture(scope="module")
def default_run():
    return run_closed_loop("default", "new", trace=True)


def _by_name(res):
    return {k.name: k for k in res.kpis}


def test_phases_follow_fig5_in_the_papers_order(default_run):
    seq = [Phase(p) for _, p in default_run.phases]
    launch = [Phase.STANDBY, Phase.GO_TO_SLIPPING, Phase.SLIPPING_CLOSING, Phase.ENGAGED]
    upshift = [
        Phase.SLIPPING_OPENING,
        Phase.SYNCHRONIZATION,
        Phase.GO_TO_SLIPPING,
        Phase.SLIPPING_CLOSING,
        Phase.ENGAGED,
    ]
    assert seq == launch + 4 * upshift
    # every transition of Fig. 5 is taken: 1->2, 2->3, 3->4, 4->5, 5->1
    pairs = set(itertools.pairwise(seq))
    for a, b in [(1, 2), (2, 3), (3, 4), (4, 5), (5, 1)]:
        assert (Phase(a), Phase(b)) in pairs
    assert default_run.faults == 0


def test_default_drive_beats_table_I_from_the_first_clutch_torque(default_run):
    """Table I with dt read in the most favourable way (first 2 N*m of clutch torque -> lock-up): shown beside
    the strict reading below, which is the headline."""
    rows = _by_name(default_run)
    assert list(rows) == SHIFTS
    for name in SHIFTS:
        r = rows[name]
        e_d, dt, acc = PAPER_TABLE_I[name]
        assert r.complete and not r.stall, name
        assert r.dt_engagement <= dt, name
        assert r.slip_accel_lockup <= 0.5 * acc, name
        assert r.E_d <= e_d, name
        assert r.omega_e_min > 60.0, name  # no-kill (eq. 20); the plant stalls below 50 rad/s
    assert not any(e.kind == "STALL" for e in default_run.events)


@pytest.mark.parametrize("name", SHIFTS)
def test_default_drive_beats_table_I_under_the_strict_reading(default_run, name):
    """The headline: dt = new gear in (launch: pedal press) -> lock-up, with E_d, lurch and no stall."""
    r = _by_name(default_run)[name]
    e_d, dt, acc = PAPER_TABLE_I[name]
    assert r.complete and not r.stall
    assert r.dt_gear_in <= dt, round(r.dt_gear_in, 3)
    assert r.slip_accel_lockup <= 0.5 * acc
    assert r.E_d <= e_d


def test_a_launch_rolling_back_on_a_grade_is_still_a_launch_row():
    # 8 % grade, no brake: the car rolls back before the clutch takes up; the launch must still be a row,
    # complete or saying why not (it was silently dropped when the launch detector needed the car at rest)
    res = run_closed_loop("launch_1_2", "new", overrides={"vehicle.grade_rad": math.atan(0.08)})
    assert res.kpis and res.kpis[0].name == "N-1"
    assert all(r.status in ("complete", "stalled", "gear not in", "no clutch torque", "no lock-up") for r in res.kpis)


def test_lockup_is_smooth_for_the_occupants(default_run):
    # peak |da/dt| of the true vehicle acceleration in the second after lock-up: well inside the ~10 m/s^3
    # comfort limit, for the launch as for the upshifts (the engine torque is handed over, not stepped)
    for r in default_run.kpis:
        assert 0.0 < r.jerk_peak < JERK_COMFORT, r.name


def test_engagement_energy_matches_the_plants_energy_integral(default_run):
    """E_d (eq. 22) against an independent quadrature: the trapezoid rule over the 1 ms samples of the true
    omega_sl * T_c, from the last sample at or before the window start (new gear in; launch: pedal press) to
    the first at or after lock-up (the plant's LOCKUP event). Within 1 %: sampling the smooth slipping
    integrand at 1 ms against the plant's 200 us RK4 integral costs far less than that."""
    lockups = [e.t for e in default_run.events if e.kind == "LOCKUP"]
    t = np.array([row["true_t"] for row in default_run.trace])
    power = np.array([row["true_omega_sl"] * row["true_T_c"] for row in default_run.trace])
    assert [r.name for r in default_run.kpis] == SHIFTS
    for r in default_run.kpis:
        assert any(abs(r.t_lockup - tl) < 1e-9 for tl in lockups), r.name
        assert r.t_request <= r.t_gear_in <= r.t_torque < r.t_lockup, r.name
        i0 = max(int(np.searchsorted(t, r.t_gear_in + 1e-9, side="right")) - 1, 0)
        i1 = int(np.searchsorted(t, r.t_lockup - 1e-9, side="left"))
        e_trap = float(np.trapezoid(power[i0 : i1 + 1], t[i0 : i1 + 1]))
        assert e_trap > 0.0, r.name
        assert r.E_d == pytest.approx(e_trap, rel=0.01), r.name


def test_kiss_point_estimate_tracks_the_true_kiss_point(default_run):
    assert default_run.kiss, "no kiss-point observation"
    assert abs(default_run.kiss[-1][1] - default_run.true_kiss) < 0.3e-3


@pytest.mark.parametrize("clutch, start_mm", [("new", 18.0), ("medium", 16.0), ("new", 14.0)])
def test_kiss_point_converges_from_a_2mm_wrong_start(clutch, start_mm):
    """2 mm too open (18 mm on the new clutch, 16 mm on the medium) or 2 mm too closed, the dangerous side
    (14 mm on the new clutch, true 16 mm: the bearing is sent past the kiss point into torque): within five
    engagements the estimate is within 0.3 mm of the true kiss point and stays there; no stall, every shift
    completes."""
    res = run_closed_loop("default", clutch, kiss_initial_mm=start_mm)
    assert abs(start_mm * 1e-3 - res.true_kiss) == pytest.approx(2e-3)
    estimates = [e for _, e, _ in res.kiss]
    assert len(estimates) >= 5
    assert all(abs(e - res.true_kiss) < 0.3e-3 for e in estimates[4:]), [round(e * 1e3, 3) for e in estimates]
    assert [r.name for r in res.kpis] == SHIFTS
    assert all(r.complete and not r.stall for r in res.kpis)
    assert not any(e.kind == "STALL" for e in res.events)


def test_the_engine_does_not_flare_when_the_clutch_lets_go(default_run):
    """Slipping-opening: an engine request that only follows T_c hat comes one engine lag late, and the engine
    gains about T_c * tau / J_e once the clutch has let go (8-9 rad/s here, each rad/s ~8 ms more of the
    drag-limited fall in the strict engagement time). Following the nominal curve ahead of the bearing must
    keep the rise over the phase's entry speed (the speed loop holds it) below half that."""
    cal = load_calibration()
    tr = default_run.trace
    phase = [row["ecu_phase"] for row in tr]
    entries = [i for i in range(1, len(tr)) if phase[i] == Phase.SLIPPING_OPENING != phase[i - 1]]
    assert len(entries) == 4
    for i in entries:
        j = i
        while phase[j] in (Phase.SLIPPING_OPENING, Phase.SYNCHRONIZATION):
            j += 1
        rise = max(row["true_omega_e"] for row in tr[i:j]) - tr[i]["true_omega_e"]
        uncompensated = tr[i]["true_T_c"] * cal.engine_lag.nominal_s / cal.model.J_e
        assert rise < 0.5 * uncompensated, (tr[i]["true_t"], rise, uncompensated)


@pytest.mark.parametrize("clutch, offset_mm", [("medium", 0.0), ("high", 0.0), ("new", 2.0), ("new", -2.0)])
def test_robust_to_wear_and_a_wrong_nominal_characteristic(default_run, clutch, offset_mm):
    """Same calibration, not retuned: all shifts complete, no stall; E_d and engagement time within 25 % of
    the new clutch's; lurch under half the paper's and the strict engagement time within the paper's (the
    issue's robustness criteria); peak jerk after
    lock-up inside the comfort bound of test_lockup_is_smooth_for_the_occupants."""
    res = run_closed_loop("default", clutch, nominal_offset_mm=offset_mm)
    base = _by_name(default_run)
    rows = _by_name(res)
    assert list(rows) == SHIFTS
    for name in SHIFTS:
        r, b = rows[name], base[name]
        assert r.complete and not r.stall, name
        assert abs(r.E_d - b.E_d) <= 0.25 * b.E_d, name
        assert abs(r.dt_engagement - b.dt_engagement) <= 0.25 * b.dt_engagement, name
        assert r.slip_accel_lockup <= 0.5 * PAPER_TABLE_I[name][2], name
        assert r.dt_gear_in <= PAPER_TABLE_I[name][1], name
        assert 0.0 < r.jerk_peak < JERK_COMFORT, name
    assert not any(e.kind == "STALL" for e in res.events)


@pytest.mark.parametrize("scenario", ["pedal30", "pedal50", "pedal70"])
def test_other_pedal_positions_complete_without_stall(scenario):
    res = run_closed_loop(scenario, "new")
    assert [k.name for k in res.kpis] == SHIFTS
    for r in res.kpis:
        assert r.complete and not r.stall and math.isfinite(r.E_d), r.name
    assert res.faults == 0


def test_one_downshift_completes_in_figure_5_order():
    res = run_closed_loop("downshift", "new")
    rows = _by_name(res)
    assert list(rows) == ["N-1", "1-2", "2-3", "3-2"]
    down = rows["3-2"]
    assert down.complete and not down.stall and down.to_gear == 2
    assert down.t_request < down.t_gear_in <= down.t_torque < down.t_lockup
    assert down.E_d > 0.0 and down.omega_e_min > 150.0
    assert not any(e.kind == "STALL" for e in res.events) and res.faults == 0
    seq = [Phase(p) for t, p in res.phases if t >= down.t_request - 0.01]
    assert seq == [
        Phase.SLIPPING_OPENING,
        Phase.SYNCHRONIZATION,
        Phase.GO_TO_SLIPPING,
        Phase.SLIPPING_CLOSING,
        Phase.ENGAGED,
    ]
    # a downshift: the new gear's synchronous speed is above the old one, so the clutch side was sped up
    gear_in = [e for e in res.events if e.kind == "GEAR_IN" and e.t >= down.t_request]
    assert gear_in and gear_in[0].detail.get("gear") == 2
