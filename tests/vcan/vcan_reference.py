"""The virtual-bus run the vcan run is judged against: ECU and plant nodes in one process on python-can's
``virtual`` interface, lockstep, same scenario; writes truth.csv and kpi.csv into OUTDIR.

Run as a module from the checkout (``python -m tests.vcan.vcan_reference OUTDIR [SCENARIO]``) so the vcan
test can compute it in parallel with the two-process vcan run inside the VM.
"""

from __future__ import annotations

import sys
import uuid
from pathlib import Path

from ecu import Ecu
from hilbus.bench import cycles
from hilbus.bus.interface import open_bus
from plant_emulator import Plant
from plant_emulator.node import write_report
from tests.nodes.pairs import run_lockstep_pair


def run(out: Path, scenario: str = "launch_1_2") -> int:
    """Lockstep run of ``scenario`` on a private virtual channel; 0 when both nodes finished cleanly."""
    out.mkdir(parents=True, exist_ok=True)
    plant = Plant.create(clutch="new", scenario=scenario)
    n_steps = cycles(plant.scenario.duration_s)
    channel = f"virtual:vcan-reference-{uuid.uuid4().hex[:8]}"
    plant_bus, ecu_bus = open_bus(channel), open_bus(channel)
    try:
        plant_result, ecu_result, plant_node, _ = run_lockstep_pair(
            plant, Ecu.create(), plant_bus, ecu_bus, n_steps, csv_path=out / "truth.csv", timeout_s=120
        )
    finally:
        plant_bus.shutdown()
        ecu_bus.shutdown()
    write_report(plant_node.app, out)
    print(plant_result.reason, f"({plant_result.steps} of {n_steps} steps)")
    ok = plant_result.exit_code == 0 and plant_result.steps == n_steps and ecu_result.exit_code == 0
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        print("usage: python -m tests.vcan.vcan_reference OUTDIR [SCENARIO]", file=sys.stderr)
        sys.exit(2)
    sys.exit(run(Path(sys.argv[1]), *sys.argv[2:]))
