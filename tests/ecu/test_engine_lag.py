"""Engine-lag identification (ecu/engine_lag.py) against a first-order engine simulated here independently."""

import math
import random

import pytest

from ecu import load_calibration
from ecu.engine_lag import lag_init, lag_step, loop_scale

CAL = load_calibration(None).engine_lag
DT = 0.001


def _identify(tau: float, gain: float = 1.0, noise: float = 0.0, seconds: float = 3.0, seed: int = 1) -> float:
    """Requests stepping every 50 ms between 20 and 120 N*m; the engine's torque follows through
    te' = (u - te)/tau (exact discretisation), reported times ``gain`` plus Gaussian noise."""
    rng = random.Random(seed)
    te, u, k = 50.0, 50.0, 0
    s = lag_init(CAL, gain * te)
    for k in range(1, int(seconds / DT)):
        u_prev = u
        te = u_prev + (te - u_prev) * math.exp(-DT / tau)
        s = lag_step(CAL, s, gain * te + rng.gauss(0.0, noise), u_prev, True, k, DT)
        if k % 50 == 0:
            u = rng.uniform(20.0, 120.0)
    return s.tau


@pytest.mark.parametrize("tau", [0.01, 0.02, 0.05, 0.1])
def test_the_lag_is_identified(tau):
    # noise-free: only the nominal prior (30 cycles of 10 N*m against ~3000 informative cycles) biases it
    assert _identify(tau) == pytest.approx(tau, rel=0.02)


def test_a_reporting_gain_error_does_not_bias_the_lag():
    # the fit's second parameter takes the report's gain (0.9: reads 10 % low), so the lag stays right
    assert _identify(0.05, gain=0.9) == pytest.approx(0.05, rel=0.02)


def test_noise_on_the_reported_torque_leaves_the_lag_within_a_tenth():
    # 1 N*m of noise (the realistic sensor set) on steps of ~35 N*m mean: a few % of scatter
    assert _identify(0.05, noise=1.0) == pytest.approx(0.05, rel=0.1)


def test_no_excitation_keeps_the_nominal_lag_and_gaps_are_not_learned_from():
    s = lag_init(CAL, 40.0)
    for k in range(1, 2000):  # steady request: |u - y| below min_step every cycle
        s = lag_step(CAL, s, 40.0, 40.5, True, k, DT)
    assert s.tau == CAL.nominal_s
    s2 = lag_step(CAL, s, 80.0, 120.0, True, 2005, DT)  # 6 cycles since the last sample: not one step of the lag
    assert s2.tau == CAL.nominal_s and s2.k_prev == 2005


def test_the_loop_shrinks_only_on_a_slower_engine():
    w = 30.0  # rad/s, kp/J_e of the shipped C2
    assert loop_scale(CAL, CAL.nominal_s, w) == 1.0
    assert loop_scale(CAL, 0.1, w) * w * 0.1 == pytest.approx(CAL.crossover_lag)
