"""Lock-up detection on a noisy slip (ecu/lock_detect.py), against numpy's own fit and synthetic slips."""

import random

import numpy as np
import pytest

from ecu import load_calibration
from ecu.lock_detect import locked, thresholds
from ecu.sample_window import SampleWindow, window_push, window_stats

P = load_calibration(None).phases
DT = 1e-3
N = round(P.lock_window / DT)
MEAN_MAX, SLOPE_MAX = thresholds(P.slip_noise, N, P.lock_sigmas, DT)


def _fill(samples):
    w = SampleWindow()
    for x in samples:
        w = window_push(w, x, N)
    return w


def test_running_sums_give_numpys_mean_and_least_squares_slope():
    rng = random.Random(3)
    xs = [5.0 - 15.0 * k * DT + rng.gauss(0.0, 0.5) for k in range(3 * N)]  # longer than the window
    mean, slope = window_stats(_fill(xs), DT)
    last = np.array(xs[-N:])
    fit = np.polyfit(np.arange(N) * DT, last, 1)
    assert mean == pytest.approx(last.mean(), abs=1e-9)
    assert slope == pytest.approx(fit[0], rel=1e-6)


def test_a_locked_clutch_under_sensor_noise_is_seen_locked():
    # zero slip plus the datasheet noise: a 4-sigma test passes on (nearly) every full window
    rng = random.Random(1)
    w, seen, total = SampleWindow(), 0, 0
    for k in range(5000):
        w = window_push(w, rng.gauss(0.0, P.slip_noise), N)
        if k >= N:
            total += 1
            seen += locked(w, N, MEAN_MAX, SLOPE_MAX, DT)
    assert seen / total > 0.99


def test_a_clutch_still_slipping_towards_lock_up_is_never_taken_for_locked():
    # the planned approach: slip falling at a_end to zero, with the same noise; locked only once it is zero
    rng = random.Random(2)
    a_end = load_calibration(None).references.a_end
    w = SampleWindow()
    for k in range(2000):
        slip = max(2.0 - a_end * k * DT, 0.0)
        w = window_push(w, slip + rng.gauss(0.0, P.slip_noise), N)
        if slip > 0.0:
            assert not locked(w, N, MEAN_MAX, SLOPE_MAX, DT), k


def test_an_empty_or_short_window_is_not_locked():
    assert not locked(SampleWindow(), N, MEAN_MAX, SLOPE_MAX, DT)
    assert not locked(_fill([0.0] * (N - 1)), N, MEAN_MAX, SLOPE_MAX, DT)
    assert locked(_fill([0.0] * N), N, MEAN_MAX, SLOPE_MAX, DT)
