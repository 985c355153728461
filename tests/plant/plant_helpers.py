"""Shared helpers for the plant tests (``tests.plant.plant_helpers``): build plants in a chosen state and drive
them with fixed commands."""

from __future__ import annotations

import numpy as np
from scipy.integrate import quad

from hilbus.contract.signals import Commands
from plant_emulator import Plant
from plant_emulator import layout as L
from plant_emulator.scenario import InitialState, Scenario


def make_scenario(duration=5.0, pedal=0.0, gear=1, v0=0.0, we0=83.776, xc0=0.020, grade=None, shifts=()):
    """A scenario with a constant pedal and the given initial state."""
    return Scenario(
        name="test",
        duration_s=duration,
        pedal_time_s=(0.0,),
        pedal_value=(pedal,),
        shifts=tuple(shifts),
        initial=InitialState(v0, gear, we0, xc0),
        grade_rad=grade,
    )


def make_plant(clutch="new", params=None, **kw) -> Plant:
    """A Plant on a synthetic scenario (see :func:`make_scenario`)."""
    return Plant.create(clutch=clutch, scenario=make_scenario(**kw), params=params)


def drive(
    plant: Plant,
    seconds: float,
    current: float,
    torque: float,
    gear: int,
    synchro: float = 0.0,
    dt: float = 1e-3,
    record=None,
):
    """Step with constant commands; optionally append truth() every cycle to ``record``."""
    cmd = Commands(current, torque, synchro, gear)
    for _ in range(int(round(seconds / dt))):
        plant.step(cmd, dt)
        if record is not None:
            record.append(plant.truth())


def engage_locked(plant: Plant) -> None:
    """Put a plant whose clutch is closed into the engaged (locked) configuration at omega_c."""
    plant.x[L.X_WE] = plant.x[L.X_WC]
    plant.z[L.Z_LOCKED] = 1


def kinetic_energy(tr: dict, params) -> float:
    """Independent kinetic + elastic energy from a truth() dict and the parameter tree [J]."""
    e, d, v = params.engine, params.driveline, params.vehicle
    gear = tr["gear"] if tr["gear"] > 0 else tr["target_gear"]
    jm = d.j_eq_kgm2(gear) if gear > 0 else d.j_m_kgm2
    ke = 0.5 * e.j_e_kgm2 * tr["omega_e"] ** 2 + 0.5 * d.j_c_kgm2 * tr["omega_c"] ** 2
    ke += 0.5 * jm * tr["omega_m"] ** 2 + 0.5 * v.j_w_kgm2 * tr["omega_w"] ** 2
    pe = damper_pe(tr["dtheta_cm"], d) + (0.5 * d.k_tw_nm_rad * tr["dtheta_mw"] ** 2 if tr["gear"] > 0 else 0.0)
    return ke + pe


def damper_pe(dth: float, d) -> float:
    """Energy in the piecewise-linear clutch damper by numerical quadrature of its torque curve [J]."""

    def torque(a):
        s = abs(a)
        k1, k2, k3, a1, b1 = (
            d.k_cm_pre_nm_rad,
            d.k_cm_main_nm_rad,
            d.k_cm_stop_nm_rad,
            d.dtheta_cm_pre_rad,
            d.dtheta_cm_stop_rad,
        )
        t = k1 * min(s, a1) + k2 * min(max(s - a1, 0.0), b1 - a1) + k3 * max(s - b1, 0.0)
        return t

    pts = [p for p in (d.dtheta_cm_pre_rad, d.dtheta_cm_stop_rad) if p < abs(dth)]
    return quad(torque, 0.0, abs(dth), points=pts or None, limit=200)[0]


def as_array(records, key):
    return np.array([r[key] for r in records])
