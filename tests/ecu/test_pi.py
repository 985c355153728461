"""PI controller: saturation, anti-windup, bumpless transfer."""

from ecu.calibration import load_calibration
from ecu.pi import PiGains, pi_bumpless, pi_step
from ecu.position_loop import position_loop


def test_saturated_output_does_not_wind_up_the_integrator():
    g = PiGains(kp=2.0, ki=50.0)
    integ = 0.0
    for _ in range(10000):  # 10 s of a large error the saturated actuator cannot remove
        u, integ = pi_step(g, integ, 10.0, 1e-3, 0.0, -5.0, 5.0)
        assert u == 5.0
    assert abs(integ) <= 10.0  # bounded by the output span, not 10 s * 50 * 10 = 5000
    # error reverses: the output leaves saturation at once (a wound-up integrator would need ~seconds)
    u, integ = pi_step(g, integ, -10.0, 1e-3, 0.0, -5.0, 5.0)
    n = 0
    while u > 0.0:
        u, integ = pi_step(g, integ, -1.0, 1e-3, 0.0, -5.0, 5.0)
        n += 1
    assert n < 250


def test_unsaturated_pi_integrates():
    g = PiGains(kp=1.0, ki=10.0)
    integ = 0.0
    for _ in range(100):
        u, integ = pi_step(g, integ, 1.0, 1e-3, 0.0, -100.0, 100.0)
    assert abs(integ - 10.0 * 1.0 * 0.1) < 1e-9
    assert abs(u - (1.0 + 1.0)) < 1e-2


def test_bumpless_integrator_reproduces_output():
    g = PiGains(kp=3.0, ki=7.0)
    integ = pi_bumpless(g, 12.0, 2.0, 1.5)
    u, _ = pi_step(g, integ, 2.0, 1e-3, 1.5, -100.0, 100.0)
    assert abs(u - 12.0) < 7.0 * 2.0 * 1e-3 + 1e-12


def test_position_loop_with_saturated_actuator_recovers_without_overshoot():
    """Closed loop on a rate-limited actuator (x' = k (I - I0), |x'| <= 0.12 m/s): a reference far beyond
    reach for 3 s saturates the current; once the reference is reachable the bearing settles without a
    windup overshoot."""
    p = load_calibration().position_loop
    dt, x, integ = 1e-3, 0.010, 0.0
    hist = []
    for k in range(6000):
        x_ref = 0.060 if k < 3000 else 0.015  # 60 mm is beyond the 25 mm stroke
        cur, integ, sat = position_loop(p, integ, x_ref, 0.0, x, dt)
        v = max(-0.12, min(0.12, 0.31 * (cur - 0.79)))
        x = min(max(x + v * dt, 0.0), 0.025)
        hist.append(x)
        if k == 2999:
            assert sat and abs(integ) <= p.i_max - p.i_min
    tail = hist[3600:]
    assert min(hist[3000:]) > 0.015 - 0.0005 or max(tail) < 0.0155
    assert abs(tail[-1] - 0.015) < 1e-4
    assert max(abs(v - 0.015) for v in tail) < 3e-4
