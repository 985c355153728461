"""The virtual-bus run the vcan run is judged against: ECU and plant nodes in one process on python-can's
``virtual`` interface, lockstep, same scenario; writes truth.csv and kpi.csv into OUTDIR.

Run as a script (``python tests/vcan/vcan_reference.py OUTDIR [SCENARIO]``) so the vcan test can compute
it in parallel with the two-process vcan run inside the VM.
"""

from __future__ import annotations

import sys
import threading
import uuid
from pathlib import Path


def run(out: Path, scenario: str = "launch_1_2") -> int:
    """Lockstep run of ``scenario`` on a private virtual channel; 0 when both nodes finished cleanly."""
    from ecu import Ecu
    from ecu.node import EcuNode
    from hilbus.bus.interface import open_bus
    from hilbus.bus.codec import Codec
    from hilbus.runtime.lockstep import BASE_PERIOD_S
    from hilbus.runtime.endpoint import NodeIO
    from plant_emulator import Plant
    from plant_emulator.node import PlantNode, TruthRecorder, write_report

    out.mkdir(parents=True, exist_ok=True)
    plant = Plant.create(clutch="new", scenario=scenario)
    n_steps = round(plant.scenario.duration_s / BASE_PERIOD_S)
    channel = f"virtual:vcan-reference-{uuid.uuid4().hex[:8]}"
    plant_bus, ecu_bus = open_bus(channel), open_bus(channel)
    recorder = TruthRecorder(out / "truth.csv", realtime=False)
    quiet = lambda line: None
    plant_node = PlantNode(NodeIO(plant_bus, Codec("PLANT")), plant, recorder=recorder, out=quiet)
    ecu_node = EcuNode(NodeIO(ecu_bus, Codec("ECU")), Ecu.create(), out=quiet)
    stop = threading.Event()
    ecu_result: list = []
    ecu_thread = threading.Thread(target=lambda: ecu_result.append(ecu_node.run_lockstep(stop, timeout_s=120)))
    ecu_thread.start()
    try:
        plant_result = plant_node.run_lockstep(n_steps, timeout_s=120)
    finally:
        stop.set()
        ecu_thread.join(timeout=60)
        recorder.close()
        plant_bus.shutdown()
        ecu_bus.shutdown()
    write_report(plant_node, out)
    print(plant_result.reason, f"({plant_result.steps} of {n_steps} steps)")
    ok = plant_result.exit_code == 0 and plant_result.steps == n_steps and ecu_result and ecu_result[0].exit_code == 0
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python tests/vcan/vcan_reference.py OUTDIR [SCENARIO]")
    sys.exit(run(Path(sys.argv[1]), *sys.argv[2:]))
