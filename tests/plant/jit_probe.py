"""Run a short open-loop drive and print the final state and events as JSON (used by test_jit.py)."""

import json
import sys

from hilbus.bench import Bench
from plant_emulator import Plant
from plant_emulator.demo import OpenLoopSequence
from plant_emulator.jit import JIT_ENABLED

n = int(sys.argv[1]) if len(sys.argv) > 1 else 1500
pl = Plant.create(scenario="launch_1_2")
pl.x[0] = 150.0  # engine above idle so the launch locks up quickly
Bench(pl, OpenLoopSequence(pl, launch_s=0.6)).run(n)
print(
    json.dumps(
        {"jit": JIT_ENABLED, "x": pl.x.tolist(), "z": pl.z.tolist(), "events": [(e.t, e.kind) for e in pl.events]}
    )
)
