"""The actuator drivers' watchdog: what the plant applies when the ECU's commands are late or stop.

A real valve driver does not de-energise on one late frame: it holds its last current until the ECU's
own watchdog trips. Here each actuator driver watches the message that carries its command and holds the
last valid value for ``command_loss_s`` (plant.toml ``[watchdog]``) after that message's last valid
frame, then de-energises: ECU_Actuation lost -> 0 A (the valve vents the chamber: the clutch closes) and
no engine torque request; ECU_GearboxCmd lost -> no synchronizer torque (the gear stays where it is).
Each message passing its DBC deadline (holding starts), being lost (de-energised) and coming back is an
event.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Protocol

from hilbus.bus.supervision import EPS_S
from hilbus.contract import mapping
from hilbus.contract.signals import Commands


class _Rx(Protocol):
    """The receive supervision as the watchdog uses it (``hilbus.bus.supervision.RxSupervisor``)."""

    def age(self, name: str, now: float) -> float: ...

    def view(self, now: float) -> Mapping[str, Mapping[str, float]]: ...

    @property
    def timeout_s(self) -> Mapping[str, float | None]: ...


@dataclass(frozen=True, slots=True)
class WatchdogEvent:
    t: float  #: plant time [s]
    kind: str  #: COMMANDS_LATE, COMMANDS_LOST, COMMANDS_BACK
    detail: str


@dataclass
class CommandWatchdog:
    """Turns the received ECU commands and their age into the commands the plant applies."""

    command_loss_s: float
    events: list[WatchdogEvent] = field(default_factory=list)
    _late: set[str] = field(default_factory=set)
    _lost: set[str] = field(default_factory=set)

    def _track(self, name: str, age: float, deadline: float | None, plant_t: float) -> bool:
        """Update ``name``'s state from its age and log the changes; True when it is lost."""
        late = age > (deadline if deadline is not None else float("inf")) + EPS_S
        lost = age > self.command_loss_s + EPS_S
        if late and name not in self._late:
            self._late.add(name)
            self.events.append(
                WatchdogEvent(plant_t, "COMMANDS_LATE", f"{name} past its DBC deadline: holding the last valid command")
            )
        if lost and name not in self._lost:
            self._lost.add(name)
            self.events.append(
                WatchdogEvent(
                    plant_t,
                    "COMMANDS_LOST",
                    f"{name}: no valid frame for {self.command_loss_s * 1e3:g} ms: de-energised",
                )
            )
        if not late and name in self._late:
            self._late.discard(name)
            self._lost.discard(name)
            self.events.append(WatchdogEvent(plant_t, "COMMANDS_BACK", f"{name} valid again"))
        return lost

    def commands(self, now: float, rx: _Rx, plant_t: float) -> Commands:
        """The commands to apply at receive time ``now`` (plant time ``plant_t`` for the events)."""
        held = mapping.signals_to_commands(rx.view(now))
        if self._track(mapping.ACTUATION, rx.age(mapping.ACTUATION, now), rx.timeout_s[mapping.ACTUATION], plant_t):
            held = replace(held, solenoid_current=0.0, engine_torque_request=0.0)
        if self._track(
            mapping.GEARBOX_CMD, rx.age(mapping.GEARBOX_CMD, now), rx.timeout_s[mapping.GEARBOX_CMD], plant_t
        ):
            held = replace(held, synchro_torque=0.0)
        return held
