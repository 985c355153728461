"""Lock-up detection that a noisy slip measurement cannot fool and cannot hide.

Through real speed sensors the measured slip omega_e - omega_c of a locked clutch is not zero but noise
(two toothed wheels: a few tenths of a rad/s per sample), and a test such as |slip| < 0.02 rad/s for 10 ms
never passes. This test looks at the last ``lock_window`` of slip samples instead (``ecu/sample_window.py``):
a locked clutch has a mean slip near zero *and* no trend, while a clutch still slipping towards lock-up
comes down with the planned slope a_end (15 rad/s^2). Both bounds come from the speed sensors' datasheet
noise (``[phases] omega_e_noise``, ``omega_c_noise``): the window mean and its least-squares slope each
within ``lock_sigmas`` of their standard deviations. The window restarts empty at every entry into
slipping-closing.
"""

from __future__ import annotations

from ecu.sample_window import SampleWindow, mean_sd, slope_sd, window_stats


def thresholds(noise: float, n: int, sigmas: float, dt: float) -> tuple[float, float]:
    """(mean, slope) bounds of a locked clutch for per-sample slip noise ``noise`` (rad/s) over n samples."""
    return sigmas * mean_sd(noise, n), sigmas * slope_sd(noise, n, dt)


def locked(w: SampleWindow, n: int, mean_max: float, slope_max: float, dt: float) -> bool:
    """A full window whose mean slip and trend are both within a locked clutch's noise."""
    if len(w.samples) < n:
        return False
    mean, slope = window_stats(w, dt)
    return abs(mean) <= mean_max and abs(slope) <= slope_max
