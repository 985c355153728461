"""The clutch-open test of slipping-opening (ecu/open_detect.py) against numpy's fit and synthetic noise."""

import random

import numpy as np
import pytest

from ecu import load_calibration
from ecu.derived import derive
from ecu.estimator import estimator_init, estimator_step
from ecu.open_detect import OpenWindow, no_torque, open_push, window_clutch_torque

CAL = load_calibration(None)
D = derive(CAL)
DT = CAL.cycle.dt
J_E = CAL.model.J_e
NOISE = CAL.phases.omega_e_noise
N = D.open_n


def _run(tc: float, te: float, seed: int, steps: int = 3000):
    """Engine speed falling by (te - tc)/J_e with the datasheet noise: yields (window, T_c hat) per cycle."""
    rng = random.Random(seed)
    w, est = OpenWindow(), estimator_init(300.0, te)
    for k in range(steps):
        omega = 300.0 + (te - tc) / J_E * k * DT + rng.gauss(0.0, NOISE)
        w = open_push(w, omega, te, N)
        est, tc_hat = estimator_step(est, omega, te, J_E, CAL.estimator.tau, DT)
        yield k, w, tc_hat


def test_the_window_torque_is_the_mean_torque_minus_J_e_times_numpys_slope():
    rng = random.Random(4)
    w, om, te = OpenWindow(), [], []
    for k in range(2 * N):
        om.append(250.0 - 80.0 * k * DT + rng.gauss(0.0, 0.5))
        te.append(-20.0 + rng.gauss(0.0, 1.0))
        w = open_push(w, om[-1], te[-1], N)
    slope = np.polyfit(np.arange(N) * DT, np.array(om[-N:]), 1)[0]
    assert window_clutch_torque(w, J_E, DT) == pytest.approx(np.mean(te[-N:]) - J_E * slope, rel=1e-9)


def test_the_bound_is_torque_open_plus_sigmas_of_the_measured_window_noise():
    # the window torque's scatter under white speed noise, measured over 4000 independent windows, is the
    # sigma the bound is built from (within 5 standard errors of an SD estimate, sigma/sqrt(2N))
    rng = np.random.default_rng(7)
    noise = rng.normal(0.0, NOISE, size=(4000, N))
    torques = []
    for row in noise:
        w = OpenWindow()
        for x in row:
            w = open_push(w, 300.0 + x, 0.0, N)
        torques.append(window_clutch_torque(w, J_E, DT))
    sigma = float(np.std(torques))
    predicted = (D.open_bound - CAL.phases.torque_open) / CAL.phases.lock_sigmas
    assert sigma == pytest.approx(predicted, rel=5.0 / np.sqrt(2 * len(torques)))


def test_an_open_clutch_under_sensor_noise_is_seen_open_on_nearly_every_window():
    # engine on its drag with the clutch open: the window says "no torque" on (nearly) every full window (a
    # 4-sigma bound: 0.99994 of them for Gaussian noise), where the per-cycle estimate is within torque_open on
    # only about 70 % of the cycles (its SD is ~3.8 N*m for this white noise, more through a real 60-2 wheel)
    seen = total = single = 0
    for k, w, tc_hat in _run(tc=0.0, te=-20.0, seed=1):
        if k >= N:
            total += 1
            seen += no_torque(w, N, J_E, D.open_bound, DT)
            single += abs(tc_hat) < CAL.phases.torque_open
    assert seen / total > 0.99
    assert single / total < 0.8


@pytest.mark.parametrize("tc", [-20.0, 20.0])
def test_a_clutch_carrying_torque_is_never_taken_for_open(tc):
    # 20 N*m is the bound plus 8 standard deviations of the window's torque
    for k, w, _ in _run(tc=tc, te=-20.0 if tc > 0 else 40.0, seed=2):
        assert not no_torque(w, N, J_E, D.open_bound, DT), k


def test_a_window_not_yet_full_is_not_open():
    w = OpenWindow()
    for _ in range(N - 1):
        w = open_push(w, 300.0, 0.0, N)
    assert not no_torque(w, N, J_E, D.open_bound, DT)
