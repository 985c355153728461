"""The names of the bus contract (dbc/amt.dbc) that code refers to, in one place, and the base cycle.

The DBC declares everything else about a message (layout, period, receive deadline and timeout action,
E2E roles, senders and receivers), and the code reads it from there (``hilbus.bus.codec.MessageSpec``).
These are only the names the nodes need to pick messages by role; ``hilbus.bus.codec.Codec`` refuses a
DBC that lacks one of them, with a one-line reason.
"""

from __future__ import annotations

BASE_PERIOD_S = 1e-3  #: the bus base cycle (the DBC's shortest GenMsgCycleTime), one plant step, one lockstep step [s]

SPEEDS, CLUTCH_LOOP, GEARBOX, DRIVER = ("PLANT_Speeds", "PLANT_ClutchLoop", "PLANT_Gearbox", "PLANT_Driver")
ACTUATION, GEARBOX_CMD, STATUS = ("ECU_Actuation", "ECU_GearboxCmd", "ECU_Status")
MEASUREMENT_MESSAGES: tuple[str, ...] = (SPEEDS, CLUTCH_LOOP, GEARBOX, DRIVER)  #: plant -> ECU
COMMAND_MESSAGES: tuple[str, ...] = (ACTUATION, GEARBOX_CMD)  #: ECU -> plant

STEP = "HIL_Step"  #: lockstep: master -> follower, after the master's frames of step k
STEP_ACK = "HIL_StepAck"  #: lockstep: follower -> master, after the follower's frames of step k
LOCKSTEP_MESSAGES: tuple[str, ...] = (STEP, STEP_ACK)
#: lockstep marker -> (step index signal, frame count signal)
MARKER_SIGNALS: dict[str, tuple[str, str]] = {
    STEP: ("StepIndex", "StepFrames"),
    STEP_ACK: ("StepAckIndex", "StepAckFrames"),
}

PLANT_CONTRACT, ECU_CONTRACT = ("PLANT_ContractId", "ECU_ContractId")
#: node -> (the message that carries its contract id, the id's signal): both nodes send theirs from start-up
CONTRACT_ID_MESSAGES: dict[str, tuple[str, str]] = {
    "PLANT": (PLANT_CONTRACT, "PlantContractId"),
    "ECU": (ECU_CONTRACT, "EcuContractId"),
}

#: who sends each message the code names (the other node receives it)
SENDERS: dict[str, str] = {
    **dict.fromkeys(MEASUREMENT_MESSAGES, "PLANT"),
    **dict.fromkeys((*COMMAND_MESSAGES, STATUS), "ECU"),
    STEP: "PLANT",
    STEP_ACK: "ECU",
    PLANT_CONTRACT: "PLANT",
    ECU_CONTRACT: "ECU",
}

#: every message the code names (the codec checks the DBC declares each, with the signals
#: ``hilbus.contract.needs`` lists, sent by the node named here)
CONTRACT_MESSAGES: tuple[str, ...] = tuple(SENDERS)
