"""The kernel's event rows: each discrete switch appends [t, kind, a, b, c] (kinds ``EV_*`` and the row
layout in :mod:`plant_emulator.layout`); :class:`plant_emulator.plant.Plant` turns them into PlantEvents."""

from __future__ import annotations

from .jit import jit_inline
from .layout import EV_MAX


@jit_inline
def push_event(ev, nev, t, kind, a, b, c):
    """Append one event row [t, kind, a, b, c] (silently dropped beyond EV_MAX rows)."""
    if nev < EV_MAX:
        ev[nev, 0] = t
        ev[nev, 1] = kind
        ev[nev, 2] = a
        ev[nev, 3] = b
        ev[nev, 4] = c
    return nev + 1
