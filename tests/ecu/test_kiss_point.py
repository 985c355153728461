"""Kiss-point observation on a synthetic engagement (estimator + learner, no ECU loops, no plant)."""

import math

import pytest

from ecu.calibration import load_calibration
from ecu.clutch_map import InverseMap
from ecu.estimator import estimator_init, estimator_step
from ecu.kiss_point import kiss_init, kiss_step


def _clutch(x, kiss, span=0.0065, t_max=315.0):
    """A worn clutch that is NOT the ECU's nominal one: other kiss point, span and capacity."""
    s = (kiss - x) / span
    return 0.0 if s <= 0 else t_max if s >= 1 else t_max * s * s * (3 - 2 * s)


def _engagement(state, cal, inv, kiss_true, rate, te=-15.0):
    """Clutch open 0.2 s, then the bearing closes at `rate` (m/s) through the kiss point; the engine
    (J_e omega' = T_e - T_c) is integrated finely and sampled at 1 ms like the ECU sees it."""
    dt, J_e, tau = 1e-3, cal.model.J_e, cal.estimator.tau
    omega, x = 250.0, kiss_true + 0.002
    est = estimator_init(omega, te)
    for k in range(700):
        if k > 200:
            x -= rate * dt
        for _ in range(10):
            omega += 1e-4 * (te - _clutch(x, kiss_true)) / J_e
        est, tc_hat = estimator_step(est, omega, te, J_e, tau, dt)
        state, observed = kiss_step(
            state, cal.kiss_point, x, tc_hat, k < 200, k > 200, inv.offset_at(cal.kiss_point.threshold), tau, dt
        )
        if observed:
            return state
    raise AssertionError("no kiss observation")


@pytest.mark.parametrize("rate", [0.006, 0.012, 0.02])
def test_single_observation_is_close_to_the_true_kiss_point(rate):
    cal = load_calibration()
    inv = InverseMap.from_clutch(cal.clutch)
    s = _engagement(kiss_init(0.016, 0.02), cal, inv, 0.0140, rate)
    assert abs(s.last_obs - 0.0140) < 0.15e-3


def test_estimate_converges_from_2mm_off_within_five_engagements():
    cal = load_calibration()
    inv = InverseMap.from_clutch(cal.clutch)
    s = kiss_init(0.016, 0.02)
    for _ in range(5):
        s = _engagement(s, cal, inv, 0.0140, 0.012)
    assert s.n_obs == 5
    assert abs(s.estimate - 0.0140) < 0.3e-3
    assert math.isfinite(s.bias) and abs(s.bias) < 0.5


def test_a_settled_estimate_moves_at_most_settled_step_per_observation():
    # a false start of torque reads the kiss point far too open; once the first observation has taught the
    # estimate, one observation may move it by gain * settled_step at most, and the engagement in progress uses
    # the observation only as far as that step
    cal = load_calibration()
    inv = InverseMap.from_clutch(cal.clutch)
    p = cal.kiss_point
    first = _engagement(kiss_init(0.016, 0.02), cal, inv, 0.0140, 0.012)
    assert first.estimate == pytest.approx(0.016 + p.gain * (first.last_obs - 0.016))  # free: from a wrong start
    s = _engagement(first, cal, inv, first.estimate + 0.005, 0.012)  # reads 5 mm more open
    assert s.last_obs - first.estimate > 0.004
    assert s.last_used == pytest.approx(first.estimate + p.settled_step)
    assert s.estimate - first.estimate == pytest.approx(p.gain * p.settled_step)
