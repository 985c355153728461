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


def _small_steps(tau: float, noise: float, fit, seconds: float = 3.0, seed: int = 2) -> float:
    """Request steps of 2.5-6 N*m every 50 ms around 60 N*m, the size a closed loop's corrections have, and
    ``noise`` N*m on the report; ``fit(u_prev, y, k)`` is called every cycle and returns its tau."""
    rng = random.Random(seed)
    te, u = 60.0, 60.0
    tau_hat = math.nan
    for k in range(1, int(seconds / DT)):
        u_prev = u
        te = u_prev + (te - u_prev) * math.exp(-DT / tau)
        tau_hat = fit(u_prev, te + rng.gauss(0.0, noise), k)
        if k % 50 == 0:
            u = te + rng.choice((-1.0, 1.0)) * rng.uniform(2.5, 6.0)
    return tau_hat


def _shipped():
    state = {"s": lag_init(CAL, 60.0)}

    def fit(u_prev: float, y: float, k: int) -> float:
        state["s"] = lag_step(CAL, state["s"], y, u_prev, True, k, DT)
        return state["s"].tau

    return fit


def _plain_least_squares():
    """An ordinary least-squares fit of the same model, written out here: no prior, no forgetting, every cycle
    with |u - y[k-1]| >= min_step."""
    acc = {"a11": 0.0, "a12": 0.0, "a22": 0.0, "r1": 0.0, "r2": 0.0, "y": 60.0}

    def fit(u_prev: float, y: float, k: int) -> float:
        p1, p2, dy = u_prev, -acc["y"], y - acc["y"]
        if abs(u_prev - acc["y"]) >= CAL.min_step:
            for key, v in (("a11", p1 * p1), ("a12", p1 * p2), ("a22", p2 * p2), ("r1", p1 * dy), ("r2", p2 * dy)):
                acc[key] += v
        acc["y"] = y
        det = acc["a11"] * acc["a22"] - acc["a12"] ** 2
        b = (acc["a11"] * acc["r2"] - acc["a12"] * acc["r1"]) / det if det > 0.0 else math.nan
        return -DT / math.log(1.0 - b) if 0.0 < b < 1.0 else math.nan

    return fit


@pytest.mark.parametrize("seed", [2, 4])
def test_report_noise_on_small_steps_does_not_make_the_engine_look_fast(seed):
    # instrumental variables are consistent under white report noise: 1 N*m moves the estimate by its scatter
    # only, judged against the same fit without noise (which the nominal prior holds a little towards 20 ms)
    clean = _small_steps(0.04, 0.0, _shipped(), seed=seed)
    assert _small_steps(0.04, 1.0, _shipped(), seed=seed) == pytest.approx(clean, rel=0.15)


def test_plain_least_squares_is_biased_there():
    # the sensitivity twin: least squares reads the same noisy 40 ms engine as much faster
    clean = _small_steps(0.04, 0.0, _plain_least_squares())
    assert clean == pytest.approx(0.04, rel=0.05)
    assert _small_steps(0.04, 1.0, _plain_least_squares()) < 0.7 * clean
