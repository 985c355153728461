"""The plant keeps nothing per step: stepping with fixed commands and reading ``truth()`` every step (as the
plant node does) leaves the traced memory flat, also when the caller's step length changes every step
(Plant._nsub is a bounded cache of sub-step counts, not a record). Its event list grows per event only."""

from __future__ import annotations

import gc
import tracemalloc

from hilbus.contract.signals import Commands
from plant_emulator import Plant


def _growth(plant: Plant, n: int, dt_of_step) -> int:
    cmd = Commands(0.8, 20.0, 0.0, 1)
    for k in range(200):  # compile / warm caches first
        plant.step(cmd, dt_of_step(k))
        plant.truth()
    gc.collect()
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        n_ev = len(plant.events)
        for k in range(n):
            plant.step(cmd, dt_of_step(k))
            plant.truth()
            plant.measurements()
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    return grown - 400 * (len(plant.events) - n_ev)  # an event (and its detail dict) is a record: allowed


def test_plant_memory_is_flat_over_many_steps():
    grown = _growth(Plant.create(scenario="default"), 15_000, lambda k: 1e-3)
    assert grown < 2000, f"{grown} B over 15 000 steps"


def test_a_step_length_varying_every_step_does_not_grow_the_plant():
    plant = Plant.create(scenario="default")
    grown = _growth(plant, 8_000, lambda k: 1e-3 * (1.0 + 1e-7 * k))  # e.g. a wall-clock dt
    assert grown < 2000, f"{grown} B over 8 000 steps (was ~76 B a step: one cache entry per dt)"
    assert len(plant._nsub) <= 8
