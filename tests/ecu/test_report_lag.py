"""The torque report's lag (ecu/report_lag.py) identified with the clutch open, against an engine simulated
here: J_e*domega_e/dt = T_e integrated finely, the report a first-order lag of T_e in closed form."""

import math
import random

import pytest

from ecu import load_calibration
from ecu.estimator import estimator_init, estimator_step
from ecu.report_lag import compensated, report_lag_init, report_lag_step

CAL = load_calibration(None)
RL = CAL.report_lag
J_E, TAU, DT = CAL.model.J_e, CAL.estimator.tau, CAL.cycle.dt


def _engine_torque(t: float) -> float:
    """Clutch-open engine torque (N*m), every 0.4 s: 0.15 s on drag (-25), then a first-order rise (30 ms) to
    +30, with a 3 Hz swing on top: the kind of transient the open phases show (slopes of some 1000 N*m/s)."""
    p = t % 0.4
    base = -25.0 if p < 0.15 else 30.0 - 55.0 * math.exp(-(p - 0.15) / 0.03)
    return base + 8.0 * math.sin(2 * math.pi * 3.0 * t)


def _fit(
    tau_r: float,
    seconds: float = 2.0,
    speed_noise: float = 0.0,
    report_noise: float = 0.0,
    seed: int = 1,
    assumed: float | None = None,
):
    """Run estimator and fit over ``seconds`` of an open clutch; returns the final fit state and the largest
    |T_c hat| over the last second (the clutch is open: the truth is 0). ``assumed``: compensate by this
    lag instead of the fitted one (the sensitivity twin)."""
    rng = random.Random(seed)
    sub = 20
    omega, report, t = 200.0, _engine_torque(0.0), 0.0
    est = estimator_init(omega, report)
    s = report_lag_init(RL, est.torque_f)
    worst = 0.0
    for _ in range(1, round(seconds / DT)):
        h = DT / sub
        for _ in range(sub):
            te = _engine_torque(t)
            omega += h * te / J_E
            # exact first-order lag of the (piecewise-constant over h) torque
            report = te + (report - te) * math.exp(-h / tau_r) if tau_r > 0.0 else te
            t += h
        y = report + rng.gauss(0.0, report_noise)
        lead = s.tau if assumed is None else assumed
        est, tc_hat = estimator_step(est, omega + rng.gauss(0.0, speed_noise), y, J_E, TAU, DT, 0.0, lead)
        s = report_lag_step(RL, s, est.torque_f, est.torque_f - J_E * est.d_omega, True, TAU, DT)
        if t > seconds - 1.0:
            worst = max(worst, abs(tc_hat))
    return s, worst


@pytest.mark.parametrize("tau_r", [0.01, 0.02, 0.05])
def test_the_report_lag_is_identified(tau_r):
    # noise-free: the prior (one cycle of 1000 N*m/s) against ~1800 fitted cycles of such slopes biases it
    # by well under 1 %; the backward-Euler filters against the exact lag leave a few % (dt/tau_r)
    s, _ = _fit(tau_r)
    assert s.tau == pytest.approx(tau_r, rel=0.05 + DT / tau_r)


def test_with_the_lag_compensated_the_open_clutch_reads_no_torque():
    # a 20 ms report reads the slopes of ~1000 N*m/s as tens of N*m of clutch torque; compensated, what is
    # left is the discretisation (dt/2 of a 1000 N*m/s slope is 0.5 N*m) and the fit's residual error
    _, worst_uncompensated = _fit(0.02, assumed=0.0)
    _, worst = _fit(0.02)
    assert worst_uncompensated > 10.0
    assert worst < 2.0


def test_crank_and_report_noise_do_not_bias_the_fit():
    # the realistic set's 0.3 rad/s on the crank speed (about 5 N*m on T_c hat per sample) and 1 N*m on the
    # report: the regressor comes from the report alone, so the speed noise only scatters the estimate
    taus = [_fit(0.02, speed_noise=0.3, report_noise=1.0, seed=k)[0].tau for k in range(4)]
    assert sum(taus) / len(taus) == pytest.approx(0.02, rel=0.1)


def test_an_unlagged_report_is_left_alone_and_a_closing_clutch_is_not_fitted():
    s, _ = _fit(0.0)
    assert abs(s.tau) < 0.002  # within the discretisation's half cycle and the clamp at 0
    s0 = report_lag_init(RL, 0.0)
    s1 = s0
    for _ in range(round(RL.settle_s / DT) - 1):  # not yet settled: the residual may still carry the clutch
        s1 = report_lag_step(RL, s1, 50.0, -40.0, True, TAU, DT)
    assert s1.tau == RL.nominal_s and s1.sxx == 0.0
    s2 = report_lag_step(RL, s1, 50.0, -40.0, False, TAU, DT)
    assert s2.open_run == 0 and s2.sxx == 0.0


def test_compensation_inverts_a_first_order_lag_through_the_filter():
    # F(T + tau_r dT/dt) for F = 1/(tau s + 1): with T = y the report of a ramp, y' = a after the transient,
    # so the compensated filtered report is the filtered ramp plus tau_r * a
    a, tau_r = 1000.0, 0.02
    tf = 0.0
    for k in range(1, 400):
        y = a * k * DT
        tf = (TAU * tf + DT * y) / (TAU + DT)
    assert compensated(tf, y, tau_r, TAU) - tf == pytest.approx(tau_r * a, rel=0.02)
