"""Lock-up detection that a noisy slip measurement cannot fool and cannot hide.

Through real speed sensors the measured slip omega_e - omega_c of a locked clutch is not zero but noise
(two toothed wheels: a few tenths of a rad/s per sample), and a test such as |slip| < 0.02 rad/s for 10 ms
never passes. This test looks at the last ``lock_window`` of slip samples instead: a locked clutch has a
mean slip near zero *and* no trend, while a clutch still slipping towards lock-up comes down with the
planned slope a_end (15 rad/s^2). Both thresholds come from the sensors' datasheet noise
(``[phases] slip_noise``, per sample): the window mean within ``lock_sigmas`` of its standard deviation
sigma/sqrt(n), and the least-squares slope within lock_sigmas of its own, sigma*sqrt(12/(n(n^2-1)))/dt.

The window holds the samples as a tuple with running sums, so a cycle costs O(1) arithmetic plus one tuple
of ``n`` floats; it restarts empty at every entry into slipping-closing.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class SlipWindow(NamedTuple):
    """The last slip samples (newest first) and their running sums."""

    samples: tuple[float, ...] = ()
    total: float = 0.0  #: sum of the samples, rad/s
    moment: float = 0.0  #: sum of i * sample, i = 0 for the newest, rad/s


def window_push(w: SlipWindow, slip: float, n: int) -> SlipWindow:
    """The window with ``slip`` (rad/s) as its newest sample, at most ``n`` samples long."""
    s = w.samples
    if len(s) < n:
        return SlipWindow((slip, *s), w.total + slip, w.moment + w.total)
    oldest = s[-1]
    return SlipWindow((slip, *s[:-1]), w.total + slip - oldest, w.moment + w.total - n * oldest)


def window_stats(w: SlipWindow, dt: float) -> tuple[float, float]:
    """(mean slip rad/s, least-squares slope rad/s^2) of the samples, taken dt apart."""
    n = len(w.samples)
    mean = w.total / n
    i_mean = (n - 1) / 2.0
    sxx = n * (n * n - 1) / 12.0
    slope_per_sample = -(w.moment - i_mean * w.total) / sxx  # i counts back in time: minus
    return mean, slope_per_sample / dt


def thresholds(noise: float, n: int, sigmas: float, dt: float) -> tuple[float, float]:
    """(mean, slope) bounds of a locked clutch for per-sample slip noise ``noise`` (rad/s) over n samples."""
    return sigmas * noise / math.sqrt(n), sigmas * noise * math.sqrt(12.0 / (n * (n * n - 1))) / dt


def locked(w: SlipWindow, n: int, mean_max: float, slope_max: float, dt: float) -> bool:
    """A full window whose mean slip and trend are both within a locked clutch's noise."""
    if len(w.samples) < n:
        return False
    mean, slope = window_stats(w, dt)
    return abs(mean) <= mean_max and abs(slope) <= slope_max
