"""Constants the controller derives once from its calibration (gains as PI objects, the inverse clutch map).

Computed when the ECU is created, never per cycle; every control-function module takes a :class:`Derived`
beside its own state.
"""

from __future__ import annotations

from dataclasses import dataclass

from ecu.calibration import Calibration
from ecu.clutch_map import InverseMap
from ecu.lock_detect import thresholds
from ecu.open_detect import torque_bound
from ecu.pi import PiGains
from hilbus.contract.signals import N_GEARS


@dataclass(frozen=True, slots=True)
class Derived:
    """The calibration and what is derived from it."""

    cal: Calibration
    inverse: InverseMap  #: inverse nominal characteristic x_c(T_c) (C4, eq. 24)
    offset_thr: float  #: m, nominal (kiss - x) at the kiss-detection threshold
    engine_gains: tuple[PiGains, ...]  #: C2 per gear (N*m*s/rad, N*m/rad)
    clutch_gains: tuple[PiGains, ...]  #: C3 per gear (K_P3, K_I3 of eq. 23)
    torque_gains: PiGains  #: C4 (m/(N*m), m/(N*m*s))
    synchro_gains: PiGains  #: synchronizer PI (N*m*s/rad, N*m/rad)
    lock_n: int  #: samples of the lock-up window
    lock_mean_max: float  #: rad/s, a locked clutch's window mean slip at most this ...
    lock_slope_max: float  #: rad/s^2, ... and its slope (ecu/lock_detect.py)
    open_n: int  #: samples of the clutch-open window
    open_bound: float  #: N*m, an open clutch's window torque at most this (ecu/open_detect.py)


def derive(cal: Calibration) -> Derived:
    """The constants of ``cal``."""
    inv = InverseMap.from_clutch(cal.clutch)
    p = cal.phases
    n = round(p.lock_window / cal.cycle.dt)
    n_open = round(p.open_window / cal.cycle.dt)
    es, cs = cal.engine_speed_loop, cal.clutch_speed_loop
    return Derived(
        cal,
        inv,
        inv.offset_at(cal.kiss_point.threshold),
        tuple(PiGains(es.kp[i], es.ki[i]) for i in range(N_GEARS)),
        tuple(PiGains(cs.kp[i], cs.ki[i]) for i in range(N_GEARS)),
        PiGains(cal.torque_loop.kp, cal.torque_loop.ki),
        PiGains(cal.synchro_loop.kp, cal.synchro_loop.ki),
        n,
        *thresholds(p.slip_noise, n, p.lock_sigmas, cal.cycle.dt),
        n_open,
        torque_bound(p.torque_open, p.omega_e_noise, cal.model.J_e, n_open, p.lock_sigmas, cal.cycle.dt),
    )
