"""The clutch-open test of slipping-opening, through noisy speed sensors.

Slipping-opening ends when the bearing is past the kiss point and the clutch carries no torque. The
per-cycle estimate T_c hat (eq. 24) differentiates the measured engine speed, and through a 60-2 wheel's
noise (0.3 rad/s per sample) its 15 ms dirty derivative scatters by 4-6 N*m: with the realistic sensor set
a test |T_c hat| < 4 N*m on 10 consecutive samples did not hold within the phase's 1 s (PHASE_TIMEOUT).
Here the clutch torque is judged over the last ``open_window`` instead: the mean reported engine torque
minus J_e times the least-squares slope of the engine speed (the same balance, eq. 8, fitted over the
window). It counts as no torque when it is within
``torque_open`` plus ``lock_sigmas`` standard deviations of the slope's noise (``ecu/sample_window.py``).
"""

from __future__ import annotations

from typing import NamedTuple

from ecu.sample_window import SampleWindow, slope_sd, window_push, window_stats


class OpenWindow(NamedTuple):
    """Engine speed and reported engine torque samples of this slipping-opening."""

    omega_e: SampleWindow = SampleWindow()
    torque: SampleWindow = SampleWindow()


def open_push(w: OpenWindow, omega_e: float, engine_torque: float, n: int) -> OpenWindow:
    """The windows with this cycle's samples (rad/s, N*m) as their newest."""
    return OpenWindow(window_push(w.omega_e, omega_e, n), window_push(w.torque, engine_torque, n))


def torque_bound(torque_open: float, omega_e_noise: float, J_e: float, n: int, sigmas: float, dt: float) -> float:
    """N*m: the largest |window clutch torque| that counts as an open clutch for a per-sample engine-speed
    noise ``omega_e_noise`` (rad/s) over n samples."""
    return torque_open + sigmas * J_e * slope_sd(omega_e_noise, n, dt)


def window_clutch_torque(w: OpenWindow, J_e: float, dt: float) -> float:
    """N*m: T_e - J_e * domega_e/dt over the window (mean torque, least-squares slope)."""
    torque, _ = window_stats(w.torque, dt)
    _, accel = window_stats(w.omega_e, dt)
    return torque - J_e * accel


def no_torque(w: OpenWindow, n: int, J_e: float, bound: float, dt: float) -> bool:
    """A full window whose clutch torque is within ``bound`` (N*m) of zero."""
    return len(w.omega_e.samples) >= n and abs(window_clutch_torque(w, J_e, dt)) <= bound
