"""Small stand-ins obeying the Plant / Ecu interfaces (docs/design.md), for node tests that must not
depend on the real physics or control law: a first-order plant and a proportional ECU."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hilbus.contract.signals import FRESH, Commands, EcuStatus, Fault, InputAges, Measurements, Phase, Synchro


@dataclass
class FakePlant:
    """omega_e follows the engine torque request with a 0.1 s lag; x_c follows the solenoid current."""

    t: float = 0.0
    omega_e: float = 100.0
    x_c: float = 0.01
    k: int = 0
    events: list = field(default_factory=list)
    last_commands: Commands | None = None

    def measurements(self) -> Measurements:
        return Measurements(
            omega_e=self.omega_e,
            omega_c=0.5 * self.omega_e,
            omega_w=0.1 * self.omega_e,
            x_c=self.x_c,
            p_a=1e5 * self.x_c,
            engine_torque=0.5 * self.omega_e,
            gear=1 + (self.k // 200) % 5,
            synchro=Synchro.IN_GEAR,
            pedal=0.5 + 0.4 * math.sin(self.t),
            shift_request=0,
        )

    def step(self, c: Commands, dt: float = 1e-3) -> None:
        self.last_commands = c
        self.omega_e += dt / 0.1 * (c.engine_torque_request - self.omega_e)
        self.x_c += dt / 0.02 * (0.01 * c.solenoid_current - self.x_c)
        self.t = (self.k + 1) * dt
        self.k += 1

    def truth(self) -> dict:
        return {"omega_e": self.omega_e, "x_c": self.x_c}


class FakeEcu:
    """Engine torque request = 150 + 100*pedal - 0.5*(omega_e - 200); current from gear; counts steps."""

    def __init__(self) -> None:
        self.steps = 0
        self.inputs: list[Measurements] = []
        self.ages: list[InputAges] = []

    def step(
        self, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False, elapsed: int = 1
    ) -> tuple[Commands, EcuStatus]:
        self.steps += 1
        self.inputs.append(m)
        self.ages.append(ages)
        faults = Fault.E2E_ERROR if e2e_error else Fault.NONE
        torque = 150.0 + 100.0 * m.pedal - 0.5 * (m.omega_e - 200.0)
        commands = Commands(
            solenoid_current=0.2 * m.gear,
            engine_torque_request=torque,
            synchro_torque=0.0,
            gear_request=m.gear,
        )
        status = EcuStatus(Phase.ENGAGED, m.gear, m.engine_torque, 0.012, faults)  # reports what it is told
        return commands, status
