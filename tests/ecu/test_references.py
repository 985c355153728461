"""Slipping-closing references: slip and its derivative reach zero together (no-lurch), no-kill floor."""

import pytest

from ecu.references import (
    clutch_accel_ff,
    clutch_torque_ff,
    engine_speed_ref,
    lockup_torque,
    plan_engagement,
    replan_launch,
    slip_ref,
)

J, J_E, LOAD, A_END, FLOOR = 4.539, 0.2, 12.0, 8.0, 90.0


def _clutch_ref(plan, t_end, dt=1e-4):
    """Clutch-speed reference integrated independently: J domega_c = T_c,ff - load (midpoint rule)."""
    w, t = 0.0, 0.0
    while t < t_end - 1e-12:
        w += dt * (clutch_torque_ff(plan, t + 0.5 * dt) - plan.load) / plan.J
        t += dt
    return w


def _upshift():
    return plan_engagement(265.0, -40.0, 240.0, 5.0, 0.35, 0.12, J, J_E, LOAD, A_END, FLOOR, driver_torque=110.0)


def _launch():
    return plan_engagement(
        84.0, 0.0, 0.0, 4.0, 1.4, 0.2, 0.812, J_E, 4.0, A_END, 80.0, driver_torque=70.0, lock_speed=125.0
    )


@pytest.mark.parametrize("make", [_upshift, _launch])
def test_slip_and_slip_rate_vanish_together_at_design_time(make):
    plan = make()
    T = plan.duration
    sl, dsl = slip_ref(plan, T)
    assert abs(sl) < 1e-9 and dsl == pytest.approx(-A_END)
    # just before T the slip is small and positive, falling at about a_end (no lurch, eq. 21)
    sl1, dsl1 = slip_ref(plan, T - 0.01)
    assert 0.0 < sl1 < 0.2 and dsl1 == pytest.approx(-A_END, abs=1.5)
    # derivative consistent with the value (central difference)
    for frac in (0.1, 0.4, 0.7, 0.95):
        t, h = frac * T, 1e-5
        num = (slip_ref(plan, t + h)[0] - slip_ref(plan, t - h)[0]) / (2 * h)
        assert slip_ref(plan, t)[1] == pytest.approx(num, rel=1e-4, abs=1e-4)
    # the slip never changes sign before T (no torque reversal), and keeps falling after it
    assert all(slip_ref(plan, k * T / 200)[0] > 0.0 for k in range(200))
    assert slip_ref(plan, T + 0.1)[0] == pytest.approx(-A_END * 0.1)


def test_engine_reference_meets_the_clutch_reference():
    plan = _upshift()
    T = plan.duration
    w_c = 240.0 + _clutch_ref(plan, T)
    w_e, dw_e = engine_speed_ref(plan, T, w_c, clutch_accel_ff(plan, T))
    assert w_e == pytest.approx(w_c, abs=1e-9)
    assert dw_e - clutch_accel_ff(plan, T) == pytest.approx(-A_END)


def test_launch_torque_target_reaches_the_lock_speed():
    plan = _launch()
    assert _clutch_ref(plan, plan.duration) == pytest.approx(125.0, abs=0.1)


def test_engine_reference_never_below_the_no_kill_floor():
    plan = plan_engagement(95.0, -200.0, 60.0, 0.0, 0.5, 0.12, 0.812, J_E, 4.0, A_END, FLOOR, driver_torque=40.0)
    for k in range(1000):
        t = k * 1e-3
        w, _ = engine_speed_ref(plan, t, 60.0 + _clutch_ref(plan, t, dt=1e-3), clutch_accel_ff(plan, t))
        assert w >= FLOOR


def test_upshift_torque_target_is_consistent_with_the_engaged_model():
    # after lock-up with T_e = driver torque: (J + J_e) a = T_e - load, T_c = T_e - J_e a (eq. 7)
    te = 120.0
    plan = plan_engagement(300.0, 0.0, 290.0, 0.0, 0.35, 0.12, J, J_E, LOAD, A_END, FLOOR, driver_torque=te)
    a = (te - LOAD) / (J + J_E)
    assert plan.tc_target == pytest.approx(te - J_E * a)


@pytest.mark.parametrize("driver_torque, te_min", [(30.0, -20.0), (60.0, -20.0), (200.0, -40.0)])
def test_an_upshift_plan_asks_no_more_engine_fall_than_its_drag_allows(driver_torque, te_min):
    # engine (8): J_e domega_e = T_e - T_c with T_e >= te_min; clutch side (9)-(10) under the plateau torque.
    # Sampled independently: the slip reference never falls faster than the two can make it fall, and a plan
    # that can be followed as designed keeps its design time (1.875 = max of the quintic's slope at T/2; the
    # lock-up slope -a_end adds +0.4375 a_end there, so a stretched plan comes within that of the limit)
    args = (300.0, 0.0, 200.0, 0.0, 0.30, 0.12, J, J_E, LOAD, A_END, FLOOR)
    plan = plan_engagement(*args, driver_torque=driver_torque, te_min=te_min)
    fall = (plan.tc_target - LOAD) / J + (plan.tc_target - te_min) / J_E
    steepest = max(-slip_ref(plan, plan.duration * k / 1000)[1] for k in range(1001))
    assert steepest <= fall * (1 + 1e-6)
    if 1.875 * 100.0 / fall <= 0.30:
        assert plan.duration == pytest.approx(0.30)
    else:
        assert steepest >= fall - 0.4375 * A_END - 1e-6


def _follow(plan, te_min, dt=1e-4):
    """Largest |slip - slip_ref| (rad/s) of two inertias driven independently of the planner's formula: the
    clutch side J domega_c = T_c,ff - load (9)-(10); the engine J_e domega_e = T_e - T_c,ff (8) with the torque
    that would follow the reference exactly, T_e = T_c,ff + J_e (domega_c + dslip_ref), but never below te_min
    (the engine on its drag: it cannot fall faster)."""
    w_c, w_e, t, worst = 0.0, plan.slip0, 0.0, 0.0
    while t < plan.duration - 1e-12:
        tc = clutch_torque_ff(plan, t)
        a_c = (tc - plan.load) / plan.J
        te = max(tc + J_E * (a_c + slip_ref(plan, t)[1]), te_min)
        w_c += dt * a_c
        w_e += dt * (te - tc) / J_E
        t += dt
        worst = max(worst, abs(w_e - w_c - slip_ref(plan, t)[0]))
    return worst


@pytest.mark.parametrize("driver_torque", [30.0, 60.0])
def test_an_engine_on_its_drag_can_follow_the_stretched_plan_and_not_the_unstretched_one(driver_torque):
    # integrated, not the planner's own fall-rate formula: with te_min the plan is stretched and the slip follows
    # it within the Euler integration's error (the slope changes by < 2000 rad/s^2 per s: O(dt) = 0.05 rad/s);
    # the same plan without te_min (not stretched) leaves its reference by rad/s while the engine sits on its drag
    te_min = -20.0
    args = (300.0, 0.0, 200.0, 0.0, 0.30, 0.12, J, J_E, LOAD, A_END, FLOOR)
    stretched = plan_engagement(*args, driver_torque=driver_torque, te_min=te_min)
    naive = plan_engagement(*args, driver_torque=driver_torque)
    assert stretched.duration > naive.duration  # the case needs stretching
    assert _follow(stretched, te_min) < 0.5
    assert _follow(naive, te_min) > 5.0


def test_upshift_torque_share_scales_the_slipping_torque():
    full = plan_engagement(300.0, 0.0, 290.0, 0.0, 0.35, 0.12, J, J_E, LOAD, A_END, FLOOR, driver_torque=120.0)
    part = plan_engagement(
        300.0, 0.0, 290.0, 0.0, 0.35, 0.12, J, J_E, LOAD, A_END, FLOOR, driver_torque=120.0, torque_share=0.3
    )
    assert part.tc_target == pytest.approx(0.3 * full.tc_target)


def test_steep_torque_ramps_are_stretched():
    plan = plan_engagement(
        300.0,
        0.0,
        290.0,
        0.0,
        0.30,
        0.12,
        J,
        J_E,
        LOAD,
        A_END,
        FLOOR,
        driver_torque=200.0,
        ramp_rate=700.0,
        ramp_margin=0.12,
    )
    assert plan.ramp_time == pytest.approx(plan.tc_target / 700.0)
    assert plan.duration == pytest.approx(plan.ramp_time + 0.12)


def _blended_launch(pedal_torque=70.0):
    return plan_engagement(
        84.0,
        0.0,
        0.0,
        4.0,
        1.4,
        0.2,
        0.812,
        J_E,
        4.0,
        A_END,
        80.0,
        driver_torque=pedal_torque,
        lock_speed=125.0,
        blend_time=0.5,
        blend_margin=0.15,
    )


def test_lockup_torque_gives_the_driver_torque_at_lock_up():
    # independent two-inertia check just before lock-up: J domega_c = T_c - load, domega_e = domega_c - a_end,
    # T_e = T_c + J_e domega_e must be the driver's torque
    J1, load, te = 0.812, 4.0, 70.0
    tc = lockup_torque(te, J1, J_E, load, A_END)
    d_c = (tc - load) / J1
    assert tc + J_E * (d_c - A_END) == pytest.approx(te)


def test_blended_launch_still_reaches_the_lock_speed_and_ends_steady_at_the_lockup_torque():
    plan = _blended_launch()
    T = plan.duration
    assert _clutch_ref(plan, T) == pytest.approx(125.0, abs=0.1)
    assert plan.tc_end == pytest.approx(lockup_torque(70.0, 0.812, J_E, 4.0, A_END))
    # the blend is complete blend_margin before T: steady torque (and clutch acceleration) at lock-up
    for t in (T - 0.15, T - 0.05, T):
        assert clutch_torque_ff(plan, t) == pytest.approx(plan.tc_end)
    assert plan.tc_target > plan.tc_end  # the plateau carries the speed the lower end torque does not


def test_replanned_launch_reaches_the_new_lock_speed_at_the_new_time():
    plan = replan_launch(_blended_launch(), 1.2, 140.0)
    assert plan.duration == pytest.approx(1.2)
    assert _clutch_ref(plan, 1.2) == pytest.approx(140.0, abs=0.1)
    sl, dsl = slip_ref(plan, 1.2)
    assert abs(sl) < 1e-9 and dsl == pytest.approx(-A_END)
