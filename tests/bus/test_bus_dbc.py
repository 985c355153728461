"""The contract dbc/amt.dbc: loads strictly, declares every attribute the nodes rely on, sized to the physics."""

from __future__ import annotations

import math
from pathlib import Path

import cantools
import pytest

from hilbus.bus.codec import DEFAULT_DBC, Codec, DbcError, load_dbc
from hilbus.contract.mapping import EPISODE_MODULO, FAULT_SIGNALS
from hilbus.contract.messages import BASE_PERIOD_S, CONTRACT_MESSAGES, LOCKSTEP_MESSAGES, MARKER_SIGNALS
from hilbus.contract.signals import Fault, Phase, Synchro

DB = cantools.database.load_file(str(DEFAULT_DBC), strict=True)
FAST = {"PLANT_Speeds", "PLANT_ClutchLoop", "ECU_Actuation"}
SLOW = {"PLANT_Gearbox", "PLANT_Driver", "ECU_GearboxCmd", "ECU_Status"}
LOCKSTEP = {"HIL_Step", "HIL_StepAck"}
CONTRACT_IDS = {"PLANT_ContractId", "ECU_ContractId"}  #: 100 ms: each node's contract id
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def enum_attr(obj, name):
    attr = obj.dbc.attributes[name]
    return attr.definition.choices[attr.value] if attr.definition.choices else attr.value


def sig(msg: str, name: str):
    return DB.get_message_by_name(msg).get_signal_by_name(name)


def test_default_dbc_is_the_repo_file():
    assert Path(__file__).resolve().parents[2] / "dbc" / "amt.dbc" == DEFAULT_DBC


def test_nodes_messages_and_bitrate():
    assert sorted(n.name for n in DB.nodes) == ["ECU", "PLANT"]
    assert {m.name for m in DB.messages} == FAST | SLOW | LOCKSTEP | CONTRACT_IDS
    assert DB.dbc.attributes["Baudrate"].value == 1_000_000
    assert len({m.frame_id for m in DB.messages}) == len(DB.messages)
    for m in DB.messages:
        assert not m.is_extended_frame and m.frame_id < 0x800
        assert len(m.senders) == 1 and m.senders[0] in ("ECU", "PLANT")
        assert m.receivers and m.senders[0] not in m.receivers


def test_every_message_declares_cycle_send_type_and_comment():
    for m in DB.messages:
        assert "GenMsgCycleTime" in m.dbc.attributes, m.name
        assert "GenMsgSendType" in m.dbc.attributes, m.name
        assert m.comment, m.name
        if m.name in LOCKSTEP:
            assert m.dbc.attributes["GenMsgCycleTime"].value == 0
            assert m.send_type == "OnEvent"
        else:
            assert m.send_type == "Cyclic"
            assert m.cycle_time == (1 if m.name in FAST else 100 if m.name in CONTRACT_IDS else 10), m.name


def test_the_names_the_code_uses_are_the_dbcs():
    """hilbus.contract.messages names messages and marker signals; the DBC declares each (the codec refuses
    a DBC that does not), the base cycle is its shortest cycle time, and the mapping's fault bits and the
    episode counter's wrap are its ECU_Status signals."""
    names = {m.name for m in DB.messages}
    assert set(CONTRACT_MESSAGES) == names and set(LOCKSTEP_MESSAGES) == LOCKSTEP
    for marker, signals in MARKER_SIGNALS.items():
        assert set(signals) <= {s.name for s in DB.get_message_by_name(marker).signals}
    assert min(m.cycle_time for m in DB.messages if m.cycle_time) / 1000 == BASE_PERIOD_S
    assert 1 << sig("ECU_Status", "FaultEpisodes").length == EPISODE_MODULO
    assert {
        s.name for s in DB.get_message_by_name("ECU_Status").signals if s.length == 1 and s.name.startswith("Fault")
    } == set(FAULT_SIGNALS.values())


def test_lockstep_messages_direction():
    step, ack = DB.get_message_by_name("HIL_Step"), DB.get_message_by_name("HIL_StepAck")
    assert step.senders == ["PLANT"] and ack.senders == ["ECU"]
    assert sig("HIL_Step", "StepIndex").length == 32 and sig("HIL_StepAck", "StepAckIndex").length == 32


def test_every_signal_has_comment_and_explicit_start_value():
    for m in DB.messages:
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name}"
            assert "GenSigStartValue" in s.dbc.attributes, f"{m.name}.{s.name}"
            assert 0 <= s.raw_initial < (1 << s.length)


def test_e2e_roles_declared_by_attribute_in_p11_layout():
    data_ids = set()
    for m in DB.messages:
        assert enum_attr(m, "E2EProfile") == "P11"
        data_ids.add(m.dbc.attributes["E2EDataID"].value)
        assert 1 <= m.dbc.attributes["E2EMaxDeltaCounter"].value <= 14
        roles = {s.name: enum_attr(s, "SigType") for s in m.signals if "SigType" in s.dbc.attributes}
        counters = [m.get_signal_by_name(n) for n, r in roles.items() if r == "MessageCounter"]
        crcs = [m.get_signal_by_name(n) for n, r in roles.items() if r == "MessageChecksum"]
        assert len(counters) == 1 and len(crcs) == 1, m.name
        assert (crcs[0].start, crcs[0].length) == (0, 8)
        assert (counters[0].start, counters[0].length) == (8, 4)
    assert len(data_ids) == len(DB.messages), "every message needs its own E2E data id"


def test_value_tables_match_the_python_enums():
    phase = sig("ECU_Status", "Phase").choices
    assert sorted(phase) == sorted(p.value for p in Phase)
    assert str(phase[Phase.SYNCHRONIZATION.value]) == "Synchronization"
    synchro = sig("PLANT_Gearbox", "SynchroState").choices
    assert sorted(synchro) == sorted(s.value for s in Synchro)
    for msg, name in (
        ("PLANT_Gearbox", "GearEngaged"),
        ("ECU_GearboxCmd", "GearRequest"),
        ("ECU_Status", "TargetGear"),
    ):
        assert sorted(sig(msg, name).choices) == [0, 1, 2, 3, 4, 5]
    shift = sig("PLANT_Driver", "ShiftRequest")
    physical = {int(k * shift.scale + shift.offset): str(v) for k, v in shift.choices.items()}
    assert physical == {-1: "Down", 0: "None", 1: "Up"}
    fault_bits = [
        s
        for s in DB.get_message_by_name("ECU_Status").signals
        if s.name.startswith("Fault") and s.name != "FaultEpisodes"
    ]
    assert len(fault_bits) == len([f for f in Fault if f]) and all(s.length == 1 and s.choices for s in fault_bits)


def covers(msg: str, name: str, lo: float, hi: float, resolution: float) -> None:
    s = sig(msg, name)
    assert s.minimum <= lo and s.maximum >= hi, f"{name} [{s.minimum}|{s.maximum}] must cover [{lo}|{hi}]"
    assert s.scale <= resolution, f"{name} resolution {s.scale} > {resolution}"
    raw_max = (s.maximum - s.offset) / s.scale
    raw_min = (s.minimum - s.offset) / s.scale
    assert raw_min >= 0 and raw_max <= (1 << s.length) - 1, f"{name}: [min|max] not representable"


def test_signal_ranges_sized_to_the_physics():
    covers("PLANT_Speeds", "EngineSpeed", 0, 750 * RPM_PER_RAD_S, 0.5)
    covers("PLANT_Speeds", "ClutchSpeed", -50 * RPM_PER_RAD_S, 750 * RPM_PER_RAD_S, 0.5)
    covers("PLANT_Speeds", "WheelSpeed", -20 * RPM_PER_RAD_S, 250 * RPM_PER_RAD_S, 0.5)
    covers("PLANT_ClutchLoop", "BearingPosition", 0, 25, 0.001)  # mm, µm-class
    covers("PLANT_ClutchLoop", "ActuatorPressure", 0, 60, 0.05)  # bar
    for msg, name in (
        ("PLANT_ClutchLoop", "EngineTorqueActual"),
        ("ECU_Actuation", "EngineTorqueRequest"),
        ("ECU_Status", "ClutchTorqueEstimate"),
    ):
        covers(msg, name, -100, 350, 0.1)
    covers("ECU_Actuation", "SolenoidCurrent", 0, 2, 0.001)  # A, <= 1 mA
    covers("ECU_Status", "KissPointEstimate", 0, 25, 0.001)
    covers("PLANT_Driver", "AccelPedal", 0, 100, 0.5)
    covers("PLANT_Driver", "BrakePedal", 0, 100, 0.5)
    for m in DB.messages:
        for s in m.signals:
            assert s.byte_order == "little_endian" and not s.is_float


def test_codec_refuses_broken_dbcs(tmp_path):
    text = DEFAULT_DBC.read_text()
    cases = {
        "missing.dbc": None,
        "garbage.dbc": "this is not a DBC\n BO_ x",
        "overlap.dbc": text.replace(" SG_ EngineSpeed : 16|16@1+", " SG_ EngineSpeed : 8|16@1+"),
        "noe2e.dbc": text.replace('BA_ "E2EProfile" BO_ 257 1;', ""),
        "norole.dbc": text.replace('BA_ "SigType" SG_ 256 Speeds_Counter 1;', ""),
        "motorola.dbc": text.replace("EngineSpeed : 16|16@1+", "EngineSpeed : 23|16@0+"),
        "renamed.dbc": text.replace("PLANT_Driver", "PLANT_Pedals"),  # a message the code names is gone
        "nocount.dbc": text.replace("StepAckFrames", "StepAckCount"),  # a lockstep marker signal is gone
    }
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_text(content)
        with pytest.raises(DbcError) as info:
            Codec("ECU", path)
        assert "\n" not in str(info.value) and str(path) in str(info.value), name
    with pytest.raises(DbcError, match="node 'TCU'"):
        Codec("TCU")
    assert load_dbc().messages  # the real file loads strictly
