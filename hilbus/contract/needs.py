"""What the code needs of each DBC signal it reads or writes: the unit the mapping converts from, the range
the physics (or the code's enumerations) must fit in, and the coarsest resolution the loops tolerate.

``hilbus.bus.dbc.check_contract`` refuses a DBC whose message lacks one of these signals or declares it in
another unit, with a narrower [min|max] or a coarser factor: one line naming the file, the message, the
signal and the fix. Physical figures: engine and disc speeds up to 750 rad/s (7160 rpm, above the engine's
rev limit), wheel speeds -20..250 rad/s (roll-back to top speed), bearing travel 0..25 mm and chamber
pressure 0..60 bar of the actuator, torques -100..350 N·m (engine drag to peak), solenoid current 0..2 A.
"""

from __future__ import annotations

from dataclasses import dataclass

from hilbus.contract.mapping import EPISODE_MODULO, FAULT_SIGNALS, RPM_PER_RAD_S
from hilbus.contract.messages import (
    ACTUATION,
    CLUTCH_LOOP,
    CONTRACT_ID_MESSAGES,
    DRIVER,
    GEARBOX,
    GEARBOX_CMD,
    MARKER_SIGNALS,
    PLANT_CONTRACT,
    SPEEDS,
    STATUS,
)
from hilbus.contract.signals import N_GEARS, Phase, Synchro


@dataclass(frozen=True, slots=True)
class SignalNeed:
    """One signal as the code uses it."""

    unit: str  #: DBC unit string the mapping assumes ("" for enumerations and counts)
    lo: float  #: the DBC [min|max] must cover [lo, hi] (DBC units)
    hi: float
    resolution: float = 1.0  #: the DBC factor must be at most this (DBC units per bit)


def _speed(lo_rad_s: float, hi_rad_s: float) -> SignalNeed:
    return SignalNeed("rpm", lo_rad_s * RPM_PER_RAD_S, hi_rad_s * RPM_PER_RAD_S, 0.5)


SYNCHRO_TORQUE_MAX = 100.0  #: N*m at the mainshaft: the command range the contract must carry (the ECU asks 40)
_TORQUE = SignalNeed("Nm", -100.0, 350.0, 0.1)
_GEAR = SignalNeed("", 0, N_GEARS)
_BIT = SignalNeed("", 0, 1)

#: the messages the code can authenticate (SecOC, hilbus.bus.secoc): the ECU's commands to the plant, which
#: issues the freshness challenges in its contract id message. A DBC enabling SecOC elsewhere is refused.
SECOC_MESSAGES: frozenset[str] = frozenset((ACTUATION, GEARBOX_CMD))
CHALLENGE_MESSAGE = PLANT_CONTRACT

#: message -> signal -> need (the E2E counter and CRC are checked by their roles, not here)
SIGNAL_NEEDS: dict[str, dict[str, SignalNeed]] = {
    SPEEDS: {"EngineSpeed": _speed(0, 750), "ClutchSpeed": _speed(-50, 750), "WheelSpeed": _speed(-20, 250)},
    CLUTCH_LOOP: {
        "BearingPosition": SignalNeed("mm", 0, 25, 0.001),
        "ActuatorPressure": SignalNeed("bar", 0, 60, 0.05),
        "EngineTorqueActual": _TORQUE,
    },
    GEARBOX: {"GearEngaged": _GEAR, "SynchroState": SignalNeed("", min(Synchro), max(Synchro))},
    DRIVER: {
        "AccelPedal": SignalNeed("%", 0, 100, 0.5),
        "ShiftRequest": SignalNeed("", -1, 1),
        "BrakePedal": SignalNeed("%", 0, 100, 0.5),
    },
    ACTUATION: {"SolenoidCurrent": SignalNeed("A", 0, 2, 0.001), "EngineTorqueRequest": _TORQUE},
    GEARBOX_CMD: {"SynchroTorque": SignalNeed("Nm", 0, SYNCHRO_TORQUE_MAX, 0.1), "GearRequest": _GEAR},
    STATUS: {
        "Phase": SignalNeed("", min(Phase), max(Phase)),
        "TargetGear": _GEAR,
        "ClutchTorqueEstimate": _TORQUE,
        "KissPointEstimate": SignalNeed("mm", 0, 25, 0.001),
        "FaultEpisodes": SignalNeed("", 0, EPISODE_MODULO - 1),
        "InputsHeld": _BIT,
        **dict.fromkeys(FAULT_SIGNALS.values(), _BIT),
    },
    **{
        marker: {index: SignalNeed("", 0, (1 << 31) - 1), frames: SignalNeed("", 0, 15)}
        for marker, (index, frames) in MARKER_SIGNALS.items()
    },
    **{message: {signal: SignalNeed("", 0, (1 << 32) - 1)} for message, signal in CONTRACT_ID_MESSAGES.values()},
}
