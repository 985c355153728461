"""The friction brake's stick/slip switch, as the clutch's (:mod:`plant_emulator.lockup`): Coulomb friction at
the wheels with a capacity set by the driver's pedal. Held, the brake gives whatever torque keeps the wheel at
rest, up to its capacity (a bound, never a torque that drives the car); sliding, its full capacity against the
wheel's motion, so it can slow the wheel to rest but never reverse it. Each hold books the kinetic energy it
removes (X_E_JUMP); the sliding brake's work is X_E_BRAKE (>= 0)."""

from __future__ import annotations

from .driveline import total_ratio
from .events import push_event
from .jit import jit, jit_inline
from .layout import (
    EV_BRAKE_HOLD,
    EV_BRAKE_SLIP,
    U_BRAKE,
    X_DMW,
    X_E_JUMP,
    X_WM,
    X_WW,
    Z_BRAKE_HELD,
    Z_BRAKEDIR,
    Z_GEAR,
)
from .param_array import P_BTW, P_JW, P_KTW
from .rhs import brake_capacity, stored_energy, wheel_held
from .vehicle import loss_torque, road_load


@jit_inline
def wheel_torque(x, z, p, ww):
    """Net torque on the wheels besides the brake's at wheel speed ww [N*m]: half-shaft torque (in gear) minus
    road load and driveline loss. At ww = 0 it is what a held brake must give (rolling resistance and loss
    vanish at rest, the grade does not)."""
    tl = road_load(ww, p)
    gear = z[Z_GEAR]
    if gear <= 0:
        return -tl
    tsh = p[P_KTW] * x[X_DMW] + p[P_BTW] * (x[X_WM] / total_ratio(gear, p) - ww)
    return tsh - tl - loss_torque(tsh, ww, p)


@jit_inline
def brake_update(x, z, p, u, t, h, ev, nev):
    """Stick/slip switch of the brake after a sub-step of h [s]: a held brake lets go when the torque it must
    give exceeds its capacity; a sliding one stops the wheel when it reaches (or crosses) rest, and holds it
    there when the torque at rest is within the capacity, else the wheel moves off the way that torque
    pushes. Nothing runs with the pedal off and the brake not holding: a drive without the brake is the
    drive without this model."""
    cap = brake_capacity(u[U_BRAKE], p)
    if z[Z_BRAKE_HELD] == 1:
        need = wheel_torque(x, z, p, 0.0)
        if abs(need) > cap:
            z[Z_BRAKE_HELD] = 0
            z[Z_BRAKEDIR] = 1 if need >= 0.0 else -1
            nev = push_event(ev, nev, t, EV_BRAKE_SLIP, need, cap, 0.0)
        return nev
    if cap <= 0.0 or wheel_held(z[Z_GEAR], p):
        z[Z_BRAKEDIR] = 1 if x[X_WW] >= 0.0 else -1  # so that a brake applied later meets the wheel's own sense
        return nev
    return brake_hold_test(x, z, p, t, h, ev, nev, cap)


@jit
def brake_hold_test(x, z, p, t, h, ev, nev, cap):
    """Sliding brake with capacity cap [N*m] > 0: hold when the wheel has crossed rest, is at rest, or would
    reach it within the next sub-step, and the torque at rest is within cap; reverse at a crossing otherwise."""
    ww = x[X_WW]
    d = z[Z_BRAKEDIR]
    crossed = ww * d < 0.0
    if not crossed and ww != 0.0:
        acc = (wheel_torque(x, z, p, ww) - cap * d) / p[P_JW]
        if not (ww * acc < 0.0 and abs(ww) <= abs(acc) * h):
            return nev
    need = wheel_torque(x, z, p, 0.0)
    hold = abs(need) <= cap
    if hold or crossed:  # the brake stopped the wheel inside the sub-step: it is at rest, not past it
        e0 = stored_energy(x, z, p)
        x[X_WW] = 0.0
        x[X_E_JUMP] += e0 - stored_energy(x, z, p)
    if hold:
        z[Z_BRAKE_HELD] = 1
        nev = push_event(ev, nev, t, EV_BRAKE_HOLD, need, cap, ww)
    elif crossed or ww == 0.0:  # it cannot hold: the wheel moves off the way the net torque pushes it
        z[Z_BRAKEDIR] = 1 if need >= 0.0 else -1
    return nev
