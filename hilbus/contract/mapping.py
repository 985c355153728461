"""Between the SI dataclasses of :mod:`hilbus.contract.signals` and the DBC's engineering-unit signal dicts.

Each ``*_to_signals`` returns ``{message name: {signal name: value}}`` ready for ``Codec.encode``; each
``signals_to_*`` takes the latest decoded values per message (e.g. ``RxSupervisor.latest``, which starts
at the DBC start values) and returns the dataclass. ``quantize_*`` give the value a field takes after one
trip through the DBC, so tests can say what the bus resolution costs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Protocol

# The message names are declared in hilbus.contract.messages; the ``X as X`` form re-exports them for the
# nodes that still pick messages as ``mapping.STATUS`` (new code imports hilbus.contract.messages).
from hilbus.contract.messages import ACTUATION as ACTUATION
from hilbus.contract.messages import CLUTCH_LOOP as CLUTCH_LOOP
from hilbus.contract.messages import COMMAND_MESSAGES as COMMAND_MESSAGES
from hilbus.contract.messages import DRIVER as DRIVER
from hilbus.contract.messages import GEARBOX as GEARBOX
from hilbus.contract.messages import GEARBOX_CMD as GEARBOX_CMD
from hilbus.contract.messages import MEASUREMENT_MESSAGES as MEASUREMENT_MESSAGES
from hilbus.contract.messages import SPEEDS as SPEEDS
from hilbus.contract.messages import STATUS as STATUS
from hilbus.contract.signals import Commands, EcuStatus, Fault, InputAges, Measurements, Phase, Synchro

RPM_PER_RAD_S = 30.0 / math.pi  #: rpm per rad/s
MM_PER_M = 1000.0
BAR_PER_PA = 1e-5
PERCENT_PER_UNIT = 100.0

FAULT_SIGNALS: dict[Fault, str] = {
    Fault.RX_TIMEOUT: "FaultRxTimeout",
    Fault.E2E_ERROR: "FaultE2E",
    Fault.PHASE_TIMEOUT: "FaultPhaseTimeout",
    Fault.STALL_RISK: "FaultStallRisk",
    Fault.SENSOR_RANGE: "FaultSensorRange",
    Fault.ACTUATOR_SATURATED: "FaultActuatorSaturated",
}

EPISODE_MODULO = 32  #: ECU_Status.FaultEpisodes wraps at 2**5 (its DBC width; tests/bus checks the two agree)

Latest = Mapping[str, Mapping[str, float]]


class AgeSource(Protocol):
    """Anything that tells the age of a received message's latest valid value and its sender's cycle
    (``RxSupervisor``)."""

    @property
    def sequence(self) -> Mapping[str, int]: ...

    def age(self, name: str, now: float) -> float: ...


class Quantizer(Protocol):
    """Anything that tells the values signals take after one trip through a message (``Codec``): the
    contract names only this, so it needs nothing of the bus package."""

    def quantize(self, name: str, signals: Mapping[str, float]) -> dict[str, float]: ...


def input_ages(rx: AgeSource, now: float) -> InputAges:
    """ECU side: the age of each measurement message at ``now`` and the plant cycle of the speed sample
    (from the receive supervision)."""
    return InputAges(
        rx.age(SPEEDS, now), rx.age(CLUTCH_LOOP, now), rx.age(GEARBOX, now), rx.age(DRIVER, now), rx.sequence[SPEEDS]
    )


def measurements_to_signals(m: Measurements) -> dict[str, dict[str, float]]:
    """Plant side: Measurements (SI) -> DBC signal values per message."""
    return {
        SPEEDS: {
            "EngineSpeed": m.omega_e * RPM_PER_RAD_S,
            "ClutchSpeed": m.omega_c * RPM_PER_RAD_S,
            "WheelSpeed": m.omega_w * RPM_PER_RAD_S,
        },
        CLUTCH_LOOP: {
            "BearingPosition": m.x_c * MM_PER_M,
            "ActuatorPressure": m.p_a * BAR_PER_PA,
            "EngineTorqueActual": m.engine_torque,
        },
        GEARBOX: {"GearEngaged": int(m.gear), "SynchroState": int(m.synchro)},
        DRIVER: {
            "AccelPedal": m.pedal * PERCENT_PER_UNIT,
            "ShiftRequest": int(m.shift_request),
            "BrakePedal": m.brake * PERCENT_PER_UNIT,
        },
    }


def _synchro(value: float) -> Synchro:
    """The synchro state a decoded value names; an undefined one reads as NEUTRAL_IDLE."""
    raw = round(value)
    return Synchro(raw) if raw in Synchro._value2member_map_ else Synchro.NEUTRAL_IDLE


def signals_to_measurements(latest: Latest) -> Measurements:
    """ECU side: latest decoded values -> Measurements (SI). An undefined synchro state reads as NEUTRAL_IDLE."""
    s, a, g, d = (latest[n] for n in MEASUREMENT_MESSAGES)
    return Measurements(
        omega_e=s["EngineSpeed"] / RPM_PER_RAD_S,
        omega_c=s["ClutchSpeed"] / RPM_PER_RAD_S,
        omega_w=s["WheelSpeed"] / RPM_PER_RAD_S,
        x_c=a["BearingPosition"] / MM_PER_M,
        p_a=a["ActuatorPressure"] / BAR_PER_PA,
        engine_torque=float(a["EngineTorqueActual"]),
        gear=round(g["GearEngaged"]),
        synchro=_synchro(g["SynchroState"]),
        pedal=d["AccelPedal"] / PERCENT_PER_UNIT,
        shift_request=round(d["ShiftRequest"]),
        brake=d["BrakePedal"] / PERCENT_PER_UNIT,
    )


def commands_to_signals(c: Commands) -> dict[str, dict[str, float]]:
    """ECU side: Commands (SI) -> DBC signal values per message."""
    return {
        ACTUATION: {"SolenoidCurrent": c.solenoid_current, "EngineTorqueRequest": c.engine_torque_request},
        GEARBOX_CMD: {"SynchroTorque": c.synchro_torque, "GearRequest": int(c.gear_request)},
    }


def signals_to_commands(latest: Latest) -> Commands:
    """Plant side: latest decoded values -> Commands (SI)."""
    return Commands(
        solenoid_current=float(latest[ACTUATION]["SolenoidCurrent"]),
        engine_torque_request=float(latest[ACTUATION]["EngineTorqueRequest"]),
        synchro_torque=float(latest[GEARBOX_CMD]["SynchroTorque"]),
        gear_request=round(latest[GEARBOX_CMD]["GearRequest"]),
    )


def status_to_signals(s: EcuStatus) -> dict[str, dict[str, float]]:
    """ECU side: EcuStatus -> DBC signal values (one bit signal per Fault flag)."""
    values: dict[str, float] = {
        "Phase": int(s.phase),
        "TargetGear": int(s.target_gear),
        "ClutchTorqueEstimate": s.clutch_torque_estimate,
        "KissPointEstimate": s.kiss_point_estimate * MM_PER_M,
    }
    for flag, name in FAULT_SIGNALS.items():
        values[name] = 1 if s.faults & flag else 0
    values["FaultEpisodes"] = s.fault_episodes % EPISODE_MODULO
    values["InputsHeld"] = 1 if s.inputs_held else 0
    return {STATUS: values}


def signals_to_status(latest: Latest) -> EcuStatus:
    """Bench side: latest decoded ECU_Status -> EcuStatus. An undefined phase number reads as FAULT."""
    v = latest[STATUS]
    raw_phase = round(v["Phase"])
    faults = Fault.NONE
    for flag, name in FAULT_SIGNALS.items():
        if v[name]:
            faults |= flag
    return EcuStatus(
        phase=Phase(raw_phase) if raw_phase in Phase._value2member_map_ else Phase.FAULT,
        target_gear=round(v["TargetGear"]),
        clutch_torque_estimate=float(v["ClutchTorqueEstimate"]),
        kiss_point_estimate=v["KissPointEstimate"] / MM_PER_M,
        faults=faults,
        fault_episodes=round(v.get("FaultEpisodes", 0)),
        inputs_held=bool(v.get("InputsHeld", 0)),
    )


def _quantized(codec: Quantizer, per_message: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """Each message's values after one trip through the DBC."""
    return {name: codec.quantize(name, values) for name, values in per_message.items()}


def quantize_measurements(m: Measurements, codec: Quantizer) -> Measurements:
    """``m`` after one trip through the DBC (resolution and [min|max] saturation)."""
    return signals_to_measurements(_quantized(codec, measurements_to_signals(m)))


def quantize_commands(c: Commands, codec: Quantizer) -> Commands:
    """``c`` after one trip through the DBC."""
    return signals_to_commands(_quantized(codec, commands_to_signals(c)))


def quantize_status(s: EcuStatus, codec: Quantizer) -> EcuStatus:
    """``s`` after one trip through the DBC."""
    return signals_to_status(_quantized(codec, status_to_signals(s)))


def quantize(obj: Measurements | Commands | EcuStatus, codec: Quantizer) -> Measurements | Commands | EcuStatus:
    """Generic form of ``quantize_*``: the value ``obj`` takes after one trip through the DBC."""
    if isinstance(obj, Measurements):
        return quantize_measurements(obj, codec)
    if isinstance(obj, Commands):
        return quantize_commands(obj, codec)
    if isinstance(obj, EcuStatus):
        return quantize_status(obj, codec)
    raise TypeError(f"cannot quantize {type(obj).__name__}: expected Measurements, Commands or EcuStatus")
