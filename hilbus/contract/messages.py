"""The message names of the bus contract (dbc/amt.dbc) that code refers to, in one place.

The DBC declares layouts, periods, deadlines and E2E roles; these are only the names the nodes' code
needs to pick messages by role. ``hilbus.bus.codec`` checks at load time that they exist.
"""

from __future__ import annotations

BASE_PERIOD_S = 1e-3  #: the bus base cycle and the plant step [s]: the fastest GenMsgCycleTime in dbc/amt.dbc

SPEEDS, CLUTCH_LOOP, GEARBOX, DRIVER = ("PLANT_Speeds", "PLANT_ClutchLoop", "PLANT_Gearbox", "PLANT_Driver")
ACTUATION, GEARBOX_CMD, STATUS = ("ECU_Actuation", "ECU_GearboxCmd", "ECU_Status")
MEASUREMENT_MESSAGES: tuple[str, ...] = (SPEEDS, CLUTCH_LOOP, GEARBOX, DRIVER)  #: plant -> ECU
COMMAND_MESSAGES: tuple[str, ...] = (ACTUATION, GEARBOX_CMD)                    #: ECU -> plant

STEP = "HIL_Step"          #: lockstep: master -> follower, after the master's frames of step k
STEP_ACK = "HIL_StepAck"   #: lockstep: follower -> master, after the follower's frames of step k
LOCKSTEP_MESSAGES: tuple[str, ...] = (STEP, STEP_ACK)
#: lockstep marker -> (step index signal, frame count signal)
MARKER_SIGNALS: dict[str, tuple[str, str]] = {STEP: ("StepIndex", "StepFrames"),
                                             STEP_ACK: ("StepAckIndex", "StepAckFrames")}
