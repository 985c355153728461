"""Clutch torque estimator, eq. (24), on a known torque input."""

import math

from ecu.estimator import EstimatorState, estimator_init, estimator_step

J_E = 0.20
TAU = 0.015
DT = 1e-3


def _run(tc_of_t, te_of_t, t_end=0.3, omega0=200.0):
    """Integrate J_e*domega_e = T_e - T_c finely (independent of the ECU's discretisation), sample at 1 ms."""
    s = estimator_init(omega0, te_of_t(0.0))
    omega, t, sub = omega0, 0.0, 20
    out = []
    for _ in range(round(t_end / DT)):
        h = DT / sub
        for _ in range(sub):
            omega += h * (te_of_t(t) - tc_of_t(t)) / J_E
            t += h
        s, tc_hat = estimator_step(s, omega, te_of_t(t), J_E, TAU, DT)
        out.append((t, tc_hat))
    return out


def test_step_in_clutch_torque_gives_first_order_response():
    # at rest T_c = T_e = 40 N*m; at t = 0 the clutch torque steps to 80 N*m: the estimate must follow
    # 40 + 40*(1 - exp(-t/tau)) (the dirty derivative's filter), although omega_e now falls
    out = _run(lambda t: 80.0, lambda t: 40.0)
    for t, tc_hat in out:
        expected = 40.0 + 40.0 * (1.0 - math.exp(-t / TAU))
        assert abs(tc_hat - expected) < 0.05 * 40.0
    assert abs(out[-1][1] - 80.0) < 0.5


def test_engine_torque_change_is_not_mistaken_for_clutch_torque():
    # engine torque ramps and oscillates, clutch torque constant 50 N*m: after the start-up transient the
    # estimate stays at 50 N*m (the engine-torque term and the derivative see the same filter)
    out = _run(lambda t: 50.0, lambda t: 20.0 + 300.0 * t + 30.0 * math.sin(2 * math.pi * 5 * t), t_end=0.5)
    late = [tc for t, tc in out if t > 0.1]
    assert max(abs(tc - 50.0) for tc in late) < 1.5


def test_sinusoidal_clutch_torque_amplitude_matches_filter():
    f = 4.0
    out = _run(lambda t: 60.0 + 40.0 * math.sin(2 * math.pi * f * t), lambda t: 60.0, t_end=1.5)
    late = [tc for t, tc in out if t > 0.75]
    amp = (max(late) - min(late)) / 2
    expected = 40.0 / math.sqrt(1.0 + (2 * math.pi * f * TAU) ** 2)
    assert abs(amp - expected) < 0.03 * 40.0


def _decelerating(samples_every: int, n: int, decel: float = -150.0, omega0: float = 250.0):
    """The engine falling freely (T_e = J_e*decel, T_c = 0): the estimator called every ``samples_every`` ms
    with the sample of that moment and h = the time between its samples; returns the T_c hat of each call."""
    te = J_E * decel
    s = EstimatorState(omega0, decel, te)  # in the steady fall already: no start-up transient
    out = []
    for i in range(1, n + 1):
        t = i * samples_every * DT
        s, tc_hat = estimator_step(s, omega0 + decel * t, te, J_E, TAU, samples_every * DT)
        out.append(tc_hat)
    return out


def test_a_call_after_several_cycles_uses_the_time_between_the_samples():
    # a realtime ECU that computes once after a 6 ms stall sees 6 ms of engine deceleration in one call:
    # over h = 6 ms that is the same deceleration (T_c hat stays at the true 0), not six times it
    every_ms = _decelerating(1, 60)
    stalled = _decelerating(6, 10)
    assert max(abs(x) for x in every_ms) < 1e-9
    assert max(abs(x) for x in stalled) < 1e-9
    # what h = 1 ms would have made of the same samples: a clutch torque of 5 * J_e * 150 / (1 + tau/dt)
    s = EstimatorState(250.0, -150.0, J_E * -150.0)
    _, wrong = estimator_step(s, 250.0 - 150.0 * 6 * DT, J_E * -150.0, J_E, TAU, DT)
    assert wrong > 5.0 * J_E * 150.0 * DT / (TAU + DT) - 1e-9


def test_no_new_sample_keeps_the_estimate():
    # the same sample again (h = 0: no frame arrived this cycle): the derivative must not decay towards zero
    s = estimator_init(250.0, -30.0)
    for i in range(1, 40):
        s, _ = estimator_step(s, 250.0 - 0.15 * i, -30.0, J_E, TAU, DT)
    s2, tc2 = estimator_step(s, s.omega_prev, -30.0, J_E, TAU, 0.0, age=DT)
    assert s2.d_omega == s.d_omega and s2.torque_f == s.torque_f and s2.lag == DT
    assert tc2 == s.torque_f - J_E * s.d_omega
