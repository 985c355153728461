"""Signal-level types of the bus contract (``dbc/amt.dbc``), in SI units.

These are what crosses the bus between the two nodes. The plant emulator produces
:class:`Measurements` and consumes :class:`Commands`; the ECU does the opposite and also
publishes :class:`EcuStatus`. The codec maps each field to a DBC signal and back; the in-process
runner hands them over directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

N_GEARS = 5  #: forward gears of the gearbox (gear signals carry 0 = neutral .. N_GEARS)


class Phase(IntEnum):
    """ECU operating phase. 1-5 are the phases of Fig. 5 of the paper, numbered as there."""

    STANDBY = 0  #: standstill, clutch open, waiting for the driver's pedal (not in the paper)
    SLIPPING_CLOSING = 1  #: clutch closing under the cascaded speed/torque/position loops (Fig. 6)
    ENGAGED = 2  #: clutch locked, engine torque follows the pedal
    SLIPPING_OPENING = 3  #: gearshift requested: omega_e ref held, x_c ref ramps open
    SYNCHRONIZATION = 4  #: clutch open, synchronizer brings the mainshaft to the new gear's speed
    GO_TO_SLIPPING = 5  #: new gear engaged, bearing moved to the estimated kiss point
    FAULT = 7  #: safe state: clutch open, engine torque to idle request


class Synchro(IntEnum):
    """Gearbox / synchronizer state reported by the plant."""

    IN_GEAR = 0  #: a gear (or neutral, gear == 0) is engaged, synchronizer idle
    SYNCHRONIZING = 1  #: out of gear, synchronizer cone active towards the requested gear
    NEUTRAL_IDLE = 2  #: out of gear, no synchronizer torque applied


class Fault(IntFlag):
    """ECU fault bits (``ECU_Status.FaultBits``)."""

    NONE = 0
    RX_TIMEOUT = 1 << 0  #: a plant message missed its receive deadline
    E2E_ERROR = 1 << 1  #: a plant message E2E INVALID, a foreign frame on an own id, or CRC/length rejects
    PHASE_TIMEOUT = 1 << 2  #: a phase did not finish within its bounded time
    STALL_RISK = 1 << 3  #: engine speed below the no-kill limit (eq. 20)
    SENSOR_RANGE = 1 << 4  #: a measured signal out of its physical range
    ACTUATOR_SATURATED = 1 << 5  #: position loop saturated for longer than allowed


@dataclass(frozen=True, slots=True)
class Measurements:
    """Plant -> ECU: what the sensors and the driver report."""

    omega_e: float  #: engine (flywheel) speed [rad/s]
    omega_c: float  #: clutch disc / gearbox input shaft speed [rad/s]
    omega_w: float  #: wheel speed [rad/s]
    x_c: float  #: throwout bearing position [m]; increasing = clutch opening
    p_a: float  #: actuator chamber pressure (gauge) [Pa]
    engine_torque: float  #: actual engine torque reported by the engine [N*m]
    gear: int  #: engaged gear, 0 = neutral, 1..5
    synchro: Synchro  #: gearbox / synchronizer state
    pedal: float  #: accelerator pedal [0..1]
    shift_request: int  #: driver shift request: +1 up, -1 down, 0 none (held until the gear changes)
    brake: float = 0.0  #: brake pedal [0..1]


@dataclass(frozen=True, slots=True)
class Commands:
    """ECU -> plant: actuator set-points."""

    solenoid_current: float  #: clutch valve solenoid current [A]
    engine_torque_request: float  #: engine torque request to the engine controller [N*m]
    synchro_torque: float  #: synchronizer cone torque magnitude at the mainshaft [N*m] (>= 0)
    gear_request: int  #: gear the gearbox shall be in, 0 = neutral, 1..5


@dataclass(frozen=True, slots=True)
class EcuStatus:
    """ECU -> bus: supervision and estimator outputs (for the bench, logs and the driver display)."""

    phase: Phase
    target_gear: int  #: gear the current/next engagement is for
    clutch_torque_estimate: float  #: T_c hat of eq. (24) [N*m]
    kiss_point_estimate: float  #: x_c bar, estimated kiss point [m]
    faults: Fault
    fault_episodes: int = 0  #: receive fault episodes since start (safe state entered on missing inputs)
    inputs_held: bool = False  #: fast inputs older than the hold limit: outputs held, loops paused


@dataclass(frozen=True, slots=True)
class InputAges:
    """Age of the latest valid value of each measurement message at this cycle [s]: the time since its
    last valid frame arrived (AUTOSAR COM deadline monitoring); ``inf`` = never received. The ECU's
    input monitor turns them into hold / safe state / recovery. With them, the plant cycle of the speed
    sample (the plant's time base, which the ECU's phase clocks follow)."""

    speeds: float = 0.0  #: PLANT_Speeds (omega_e, omega_c, omega_w), 1 ms
    clutch_loop: float = 0.0  #: PLANT_ClutchLoop (x_c, p_a, T_e), 1 ms
    gearbox: float = 0.0  #: PLANT_Gearbox (gear, synchro), 10 ms
    driver: float = 0.0  #: PLANT_Driver (pedal, shift request, brake pedal), 10 ms
    #: the plant cycle of the latest PLANT_Speeds sample: the plant's cycles sent up to it, counted by the
    #: receive supervision from the E2E alive counter (``RxSupervisor.sequence``); the difference between two
    #: calls is the plant time between their samples, which a stalled plant (a pause of the car) does not
    #: advance while the wall clock runs on. None: not counted (the controller takes its own elapsed cycles)
    plant_cycle: int | None = None

    @property
    def fast(self) -> float:
        """Age of the older of the two 1 ms messages [s]."""
        return max(self.speeds, self.clutch_loop)

    @property
    def slow(self) -> float:
        """Age of the older of the two 10 ms messages [s]."""
        return max(self.gearbox, self.driver)


FRESH = InputAges()  #: every input received this cycle (the in-process bench)
