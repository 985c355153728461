"""A sliding window of the last n samples with running sums: its mean and least-squares slope in O(1).

Lock-up detection (``ecu/lock_detect.py``) and the clutch-open test (``ecu/open_detect.py``) judge a noisy
signal by its mean and trend over a window rather than by single samples, with bounds taken from the
sensors' per-sample noise: for white noise of SD sigma over n samples dt apart the mean has the SD
sigma/sqrt(n) and the least-squares slope sigma*sqrt(12/(n(n^2-1)))/dt.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class SampleWindow(NamedTuple):
    """The last samples (newest first) and their running sums."""

    samples: tuple[float, ...] = ()
    total: float = 0.0  #: sum of the samples
    moment: float = 0.0  #: sum of i * sample, i = 0 for the newest


def window_push(w: SampleWindow, x: float, n: int) -> SampleWindow:
    """The window with ``x`` as its newest sample, at most ``n`` samples long."""
    s = w.samples
    if len(s) < n:
        return SampleWindow((x, *s), w.total + x, w.moment + w.total)
    oldest = s[-1]
    return SampleWindow((x, *s[:-1]), w.total + x - oldest, w.moment + w.total - n * oldest)


def window_stats(w: SampleWindow, dt: float) -> tuple[float, float]:
    """(mean, least-squares slope per second) of the samples, taken dt apart; the window must not be empty."""
    n = len(w.samples)
    mean = w.total / n
    if n < 2:
        return mean, 0.0
    i_mean = (n - 1) / 2.0
    sxx = n * (n * n - 1) / 12.0
    slope_per_sample = -(w.moment - i_mean * w.total) / sxx  # i counts back in time: minus
    return mean, slope_per_sample / dt


def mean_sd(noise: float, n: int) -> float:
    """SD of the window mean of n samples of white noise with per-sample SD ``noise``."""
    return noise / math.sqrt(n)


def slope_sd(noise: float, n: int, dt: float) -> float:
    """SD of the least-squares slope (per second) of n samples dt apart of white noise with SD ``noise``."""
    return noise * math.sqrt(12.0 / (n * (n * n - 1))) / dt
