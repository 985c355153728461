"""RxSupervisor: the DBC's receive deadlines (GenMsgTimeoutTime), first timeout vs timeout, latest valid values
with their age, the substitute policy past the deadline (RxTimeoutAction), counts."""

from __future__ import annotations

import can
import pytest

from hilbus.bus.codec import Codec, Rejected
from hilbus.bus.dbc import DEFAULT_DBC
from hilbus.bus.supervision import RxState, RxSupervisor
from hilbus.cli.summary import lateness_line, traffic_table


def test_first_timeout_then_ok_then_timeout():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=100.0)
    assert sup.timeout_s["PLANT_Speeds"] == pytest.approx(3e-3)
    assert sup.timeout_s["PLANT_Gearbox"] == pytest.approx(30e-3)
    assert sup.timeout_s["HIL_Step"] is None
    assert sup.state("PLANT_Speeds", 100.002) is RxState.WAITING
    assert sup.update(100.002) == []
    assert sup.state("PLANT_Speeds", 100.0031) is RxState.FIRST_TIMEOUT
    assert sup.update(100.0031) == ["PLANT_Speeds", "PLANT_ClutchLoop"]
    assert set(sup.update(100.031)) == {"PLANT_Speeds", "PLANT_ClutchLoop", "PLANT_Gearbox", "PLANT_Driver"}
    sup.on_frame(ecu.decode(plant.encode("PLANT_Speeds", {"EngineSpeed": 900.0})), 100.040)
    assert sup.state("PLANT_Speeds", 100.042) is RxState.OK
    assert sup.state("PLANT_Speeds", 100.0431) is RxState.TIMEOUT
    assert "PLANT_Speeds" in sup.update(100.0431)
    assert sup.counts["PLANT_Speeds"].timeouts == 2  # the first timeout, then the timeout
    assert sup.state("HIL_Step", 1e6) is RxState.WAITING  # lockstep marker: no deadline by default


def test_latest_values_change_only_on_valid_frames():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    assert sup.latest["PLANT_Speeds"] == {"EngineSpeed": 0.0, "ClutchSpeed": 0.0, "WheelSpeed": 0.0}
    good = plant.encode("PLANT_Speeds", {"EngineSpeed": 1500.0})
    assert sup.on_frame(ecu.decode(good), 0.001) is not None
    bad = can.Message(arbitration_id=good.arbitration_id, data=bytearray(good.data), is_extended_id=False)
    bad.data[3] ^= 0x10
    assert sup.on_frame(ecu.decode(bad), 0.002) is None
    assert sup.on_frame(ecu.decode(good), 0.002) is None  # repeat
    assert sup.latest["PLANT_Speeds"]["EngineSpeed"] == 1500.0
    sup.on_frame(ecu.decode(can.Message(arbitration_id=0x321, data=b"\x00", is_extended_id=False)), 0.003)
    sup.on_frame(ecu.decode(ecu.encode("ECU_Status", {})), 0.003)
    c = sup.counts["PLANT_Speeds"]
    assert c.received == 1 and c.rejected["crc"] == 1 and c.rejected["counter_repeat"] == 1
    assert sup.unknown == {0x321: 1} and sup.other == {"ECU_Status": {"not_rx": 1}}
    assert sup.total_rejected() == 4
    table = traffic_table(sup, {"ECU_Status": 1})
    assert "PLANT_Speeds" in table and "0x321" in table and "total rejected: 4" in table


def test_after_a_timeout_the_counter_check_restarts():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    frame = plant.encode("PLANT_Speeds", {})
    sup.on_frame(ecu.decode(frame), 0.001)
    plant._by_name["PLANT_Speeds"].counter = 0  # the peer restarted: its counter is 0 again
    again = plant.encode("PLANT_Speeds", {"EngineSpeed": 700.0})
    assert isinstance(ecu.decode(again), Rejected)
    sup.update(0.010)
    assert sup.on_frame(ecu.decode(again), 0.011) is not None
    assert sup.latest["PLANT_Speeds"]["EngineSpeed"] == 700.0


def test_overrides_and_lost_frames():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0, timeouts_s={"HIL_Step": 0.5}, first_timeout_s=2.0)
    assert sup.timeout_s["HIL_Step"] == 0.5 and sup.first_timeout_s["PLANT_Speeds"] == 2.0
    assert sup.update(1.0) == []
    for k in range(8):
        frame = plant.encode("PLANT_Speeds", {})
        if k not in (2, 5, 6):  # one frame lost on the way, later two in a row
            sup.on_frame(ecu.decode(frame), 1.0 + k * 1e-3)
    c = sup.counts["PLANT_Speeds"]
    # one lost frame is a counter step of 2 (MaxDeltaCounter): used, the gap counted; two lost are a step of
    # 3: WRONGSEQUENCE, that frame not used (its counter is the new reference: the next one is used again)
    assert c.lost == 1 and c.received == 4 and c.rejected["counter_jump"] == 1


def test_lateness_line():
    line = lateness_line(
        {
            "period_s": 1e-3,
            "cycles": 10,
            "lateness_p50_s": 5e-6,
            "lateness_p99_s": 2e-5,
            "lateness_max_s": 1e-4,
            "overruns": 1,
            "skipped": 0,
        }
    )
    assert "p50 5 µs" in line and "p99 20 µs" in line and "max 100 µs" in line and "overruns 1" in line


def test_age_and_longest_gap():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    assert sup.age("PLANT_Speeds", 5.0) == float("inf")
    for t in (0.001, 0.002, 0.009):
        sup.on_frame(ecu.decode(plant.encode("PLANT_Speeds", {})), t)
    assert sup.age("PLANT_Speeds", 0.0125) == pytest.approx(0.0035)
    assert sup.counts["PLANT_Speeds"].longest_gap_s == pytest.approx(0.007)


def test_a_counter_gap_across_a_timeout_is_not_counted_as_lost_frames():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    sup.on_frame(ecu.decode(plant.encode("PLANT_Speeds", {})), 0.001)
    for _ in range(5):
        plant.encode("PLANT_Speeds", {})  # five frames that never arrive ...
    sup.update(0.010)  # ... for longer than the 3 ms deadline
    sup.on_frame(ecu.decode(plant.encode("PLANT_Speeds", {})), 0.011)
    c = sup.counts["PLANT_Speeds"]
    assert c.timeouts == 1 and c.lost == 0 and c.received == 2


def test_replace_substitutes_the_start_values_past_the_deadline(tmp_path):
    """A message declared RxTimeoutAction Replace reads as its GenSigStartValue once past its deadline;
    Hold (the default) keeps the last valid value."""
    text = DEFAULT_DBC.read_text().replace('BA_ "RxTimeoutAction" BO_ 514 0;', 'BA_ "RxTimeoutAction" BO_ 514 1;')
    dbc = tmp_path / "replace.dbc"
    dbc.write_text(text)
    plant, ecu = Codec("PLANT", dbc), Codec("ECU", dbc)
    assert ecu.rx["PLANT_Driver"].timeout_action == "replace" and ecu.rx["PLANT_Speeds"].timeout_action == "hold"
    sup = RxSupervisor(ecu, start=0.0)
    sup.on_frame(ecu.decode(plant.encode("PLANT_Driver", {"AccelPedal": 40.0, "ShiftRequest": 1})), 0.0)
    sup.on_frame(ecu.decode(plant.encode("PLANT_Speeds", {"EngineSpeed": 900.0})), 0.0)
    assert sup.values("PLANT_Driver", 0.030)["AccelPedal"] == 40.0  # at the 30 ms deadline: still held
    replaced = sup.values("PLANT_Driver", 0.031)
    assert replaced["AccelPedal"] == 0.0 and replaced["ShiftRequest"] == 0.0  # start values (raw 1 = "None")
    assert sup.view(0.031)["PLANT_Speeds"]["EngineSpeed"] == 900.0  # Hold: the last valid value
    assert sup.latest["PLANT_Driver"]["AccelPedal"] == 40.0  # the record itself is kept


def test_seen_line_names_what_arrived_instead():
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    good = plant.encode("PLANT_Speeds", {})
    bad = can.Message(
        arbitration_id=good.arbitration_id, data=bytes([good.data[0] ^ 1]) + bytes(good.data[1:]), is_extended_id=False
    )
    sup.on_frame(ecu.decode(bad), 0.0)
    sup.on_frame(ecu.decode(can.Message(arbitration_id=0x111, data=b"\x00" * 5, is_extended_id=False)), 0.0)
    line = sup.seen_line()
    assert "PLANT_Speeds rejected crc×1" in line and "0x111×1" in line


def test_one_stray_contract_id_frame_does_not_end_a_run_two_of_a_stream_do():
    """A random frame passes the CRC-8 1 time in 256: one on the peer's contract id carrying another id must
    not be a contract mismatch (the fuzz of issue 11 ended a run so); the peer's stream repeating it is."""
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    other = {"PlantContractId": ecu.contract_id ^ 0x5A5A}
    own = {"PlantContractId": ecu.contract_id}
    sup.on_frame(ecu.decode(plant.encode("PLANT_ContractId", other)), 0.1)
    sup.on_frame(ecu.decode(plant.encode("PLANT_ContractId", own)), 0.2)
    assert sup.contract_mismatch is None
    sup.on_frame(ecu.decode(plant.encode("PLANT_ContractId", other)), 0.3)
    assert sup.contract_mismatch is None
    sup.on_frame(ecu.decode(plant.encode("PLANT_ContractId", other)), 0.4)
    assert sup.contract_mismatch is not None and f"{other['PlantContractId']:#010x}" in sup.contract_mismatch


def test_the_sequence_counts_the_senders_cycles_of_the_used_sample():
    # the plant's time base as the ECU sees it (InputAges.plant_cycle): one per frame sent, lost ones included
    plant, ecu = Codec("PLANT"), Codec("ECU")
    sup = RxSupervisor(ecu, start=0.0)
    sent = [plant.encode("PLANT_Speeds", {"EngineSpeed": 100.0 * k}) for k in range(1, 7)]
    for k in (0, 1, 3):  # the third frame lost on the way: a counter step of 2
        sup.on_frame(ecu.decode(sent[k]), 1e-3 * k)
    assert sup.sequence["PLANT_Speeds"] == 4 and sup.sequence["PLANT_ClutchLoop"] == 0
    sup.on_frame(ecu.decode(sent[3]), 0.004)  # a repeat is no new cycle; the values go back to the confirmed frame
    assert sup.latest["PLANT_Speeds"]["EngineSpeed"] == 200.0 and sup.sequence["PLANT_Speeds"] == 2
    sup.update(0.010)  # a receive timeout: the counter gap across it is unknown, the next frame counts one
    sup.on_frame(ecu.decode(sent[5]), 0.011)
    assert sup.latest["PLANT_Speeds"]["EngineSpeed"] == 600.0 and sup.sequence["PLANT_Speeds"] == 3
