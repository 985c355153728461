"""The contract each node checks at start (hilbus.bus.dbc.check_contract against hilbus.contract.needs) and
the contract id both nodes announce (hilbus.bus.dbc.contract_id): a DBC that breaks what the code relies on
is one line naming the file, the message and the part; two DBCs that differ in what matters have other ids."""

from __future__ import annotations

from pathlib import Path

import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.dbc import DEFAULT_DBC, DbcError

TEXT = DEFAULT_DBC.read_text()


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _without(word: str) -> str:
    return "".join(line for line in TEXT.splitlines(True) if word not in line)


BROKEN = {
    # name: (DBC text, words the one line must name)
    "no_signal": (_without("EngineSpeed"), ("PLANT_Speeds", "EngineSpeed")),
    "unit": (TEXT.replace('[0|8000] "rpm"', '[0|8000] "rad/s"'), ("EngineSpeed", "unit", "rpm")),
    "range": (TEXT.replace("(0.0005,0) [0|2]", "(0.0005,0) [0|1.5]"), ("SolenoidCurrent", "range")),
    "factor": (TEXT.replace("AccelPedal : 16|10@1+ (0.1,0)", "AccelPedal : 16|10@1+ (1,0)"), ("AccelPedal", "factor")),
    "sender": (TEXT.replace("BO_ 272 ECU_Actuation: 8 ECU", "BO_ 272 ECU_Actuation: 8 PLANT"), ("ECU_Actuation",)),
    "gear_range": (
        TEXT.replace("GearRequest : 12|3@1+ (1,0) [0|5]", "GearRequest : 12|3@1+ (1,0) [0|4]"),
        ("GearRequest",),
    ),
    "data_id": (TEXT.replace('"E2EDataID" BO_ 257 4098', '"E2EDataID" BO_ 257 4097'), ("E2EDataID", "4097")),
    "state_machine": (TEXT.replace('BA_DEF_DEF_  "E2EWindowSize" 8;', 'BA_DEF_DEF_  "E2EWindowSize" 1;'), ("window",)),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
@pytest.mark.parametrize("node", ["ECU", "PLANT"])
def test_a_dbc_breaking_the_contract_is_one_line(tmp_path, case, node):
    text, words = BROKEN[case]
    path = _write(tmp_path, f"{case}.dbc", text)
    with pytest.raises(DbcError) as info:
        Codec(node, path)
    line = str(info.value)
    assert "\n" not in line and str(path) in line, line
    for word in words:
        assert word in line, line


def test_the_shipped_contract_passes_and_both_nodes_compute_one_id():
    ecu, plant = Codec("ECU"), Codec("PLANT")
    assert ecu.contract_id == plant.contract_id
    assert ecu.contract_tx == ("ECU_ContractId", "EcuContractId") and ecu.contract_rx == plant.contract_tx


def test_the_id_changes_with_what_matters_and_only_with_that(tmp_path):
    own = Codec("ECU").contract_id
    same = {
        "comment": TEXT.replace("Fast-loop set-points of the ECU", "Set-points"),
        "value table": TEXT.replace('3 "Gear3"', '3 "Third"'),
    }
    for name, text in same.items():
        assert Codec("ECU", _write(tmp_path, f"{name}.dbc", text)).contract_id == own, name
    other = {
        "moved id": TEXT.replace("BO_ 272 ", "BO_ 273 ").replace("SG_ 272 ", "SG_ 273 "),
        "scaling": TEXT.replace("SolenoidCurrent : 12|12@1+ (0.0005,0)", "SolenoidCurrent : 12|12@1+ (0.0006,0)"),
        "data id": TEXT.replace('"E2EDataID" BO_ 272 8193', '"E2EDataID" BO_ 272 8199'),
        "max delta": TEXT.replace('"E2EMaxDeltaCounter" BO_ 272 2', '"E2EMaxDeltaCounter" BO_ 272 3'),
        "period": TEXT.replace('"GenMsgCycleTime" BO_ 528 10', '"GenMsgCycleTime" BO_ 528 20'),
    }
    for name, text in other.items():
        assert Codec("ECU", _write(tmp_path, f"{name}.dbc", text)).contract_id != own, name


def test_every_signal_the_mapping_carries_is_in_the_contract():
    # the signals the nodes encode and decode (hilbus/contract/mapping.py) against the needs the start-up check
    # enforces: a signal missing here would pass check_contract and fail mid-run with a KeyError
    from hilbus.contract.mapping import commands_to_signals, measurements_to_signals, status_to_signals
    from hilbus.contract.needs import SIGNAL_NEEDS
    from hilbus.contract.signals import Commands, EcuStatus, Measurements, Phase

    m = Measurements(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1, 0, 0.0, 0)
    c = Commands(0.0, 0.0, 0.0, 1)
    s = EcuStatus(Phase.STANDBY, 1, 0.0, 0.0, 0, 0, False)
    for table in (measurements_to_signals(m), commands_to_signals(c), status_to_signals(s)):
        for message, signals in table.items():
            missing = set(signals) - set(SIGNAL_NEEDS[message])
            assert not missing, (message, missing)
