"""CycleClock keeps an absolute grid: no drift, overruns counted and skipped without losing the phase."""

from __future__ import annotations

import statistics
import time

import pytest

from hilbus.runtime.clock import CycleClock


def test_no_drift_over_two_seconds():
    period = 2e-3
    clock = CycleClock(period)
    clock.start()
    t0 = clock._t0
    n = 1000
    wakes = []
    for _ in range(n):
        clock.wait()
        wakes.append(time.monotonic_ns() - (t0 + clock.k * clock.period_ns))
    st = clock.stats()
    assert st["cycles"] == n
    # Absolute deadlines: the typical lateness at the end equals the one at the start, so the mean period
    # error over the run is far below 1 µs. A relative sleep would add its ~60 µs oversleep every cycle
    # (~50 ms after 1000 cycles). Medians keep a busy shared machine's outliers out.
    drift_ns = statistics.median(wakes[-100:]) - statistics.median(wakes[:100])
    assert abs(drift_ns) / (n - 100) < 1000, f"drift {drift_ns / 1e3:.0f} µs over {n} cycles"
    assert abs(st["mean_period_s"] - period) < st["lateness_max_s"] / (n - 1) + 1e-6
    for key in ("lateness_p50_s", "lateness_p99_s", "lateness_max_s", "overruns", "skipped", "lateness_mean_s"):
        assert key in st
    assert 0 <= st["lateness_p50_s"] <= st["lateness_p99_s"] <= st["lateness_max_s"] + 1e-6


def test_overrun_is_counted_and_the_grid_kept():
    period = 2e-3
    clock = CycleClock(period)
    clock.start()
    t0 = clock._t0
    for _ in range(5):
        clock.wait()
    time.sleep(3.5 * period)  # the "work" of one cycle takes 3.5 periods
    clock.wait()
    assert clock.stats()["overruns"] >= 1 and clock.stats()["skipped"] >= 2
    for _ in range(5):
        clock.wait()
    now = time.monotonic_ns()
    # still on the grid t0 + k*T: the last wake-up is within a fraction of a period after deadline k
    assert 0 <= now - (t0 + clock.k * clock.period_ns) < clock.period_ns
    assert clock.k >= 5 + 3 + 5


def test_catch_up_mode_runs_missed_cycles():
    clock = CycleClock(2e-3, skip_missed=False)
    clock.start()
    time.sleep(10e-3)
    late = [clock.wait() for _ in range(4)]
    assert clock.stats()["skipped"] == 0 and clock.k == 4 and late[0] > late[-1]


def test_bad_period():
    with pytest.raises(ValueError):
        CycleClock(0.0)


def test_stall_lateness_is_measured_from_the_missed_deadline():
    """A 5 ms stall in a 1 ms loop: the wake-up is >= 4 ms late against the deadline it missed (not a few
    µs against the one skipped to), and the skipped deadlines count as overruns; the grid is kept."""
    clock = CycleClock(1e-3)
    clock.start()
    t0 = clock._t0
    for _ in range(5):
        clock.wait()
    k_before, skipped_before = clock.k, clock.skipped  # a loaded host may have skipped some already
    time.sleep(5e-3)  # the deliberate stall
    late = clock.wait()
    st = clock.stats()
    skipped = st["skipped"] - skipped_before
    assert late >= 4e-3 and st["lateness_max_s"] >= 4e-3
    assert skipped >= 4
    assert st["overruns"] >= 1 + st["skipped"]
    assert clock.k == k_before + 1 + skipped
    clock.wait()
    assert 0 <= time.monotonic_ns() - (t0 + clock.k * clock.period_ns) < clock.period_ns
