"""ECU and plant as two processes on a real SocketCAN vcan0 (lockstep, launch and one upshift), checked from
what ``candump -L vcan0`` recorded, decoded with cantools against dbc/amt.dbc, and against the virtual-bus
run of the same scenario. Needs vcan0: run inside ``tools/vcan-vm`` where the kernel has no CAN."""

from __future__ import annotations

import itertools
import math
from collections import defaultdict

import cantools
import pytest
from e2e.p11 import e2e_p11_check

from tests.vcan.vcan_helpers import (
    CHANNEL,
    DBC,
    SCENARIO,
    UNDEFINED_ID,
    Frame,
    VcanRun,
    bad_frames,
    p11_crc,
    parse_candump,
    traffic_rows,
)

pytestmark = pytest.mark.vcan

# Fig. 5 of the paper: a launch from standstill enters at "go to slipping" (bearing to the kiss point), then
# slipping-closing until lock-up; the upshift runs the whole cycle engaged -> slipping-opening ->
# synchronization -> go to slipping -> slipping-closing -> engaged. Standby (0) precedes the pedal press.
PAPER_PHASES_LAUNCH_AND_ONE_UPSHIFT = [0, 5, 1, 2, 3, 4, 5, 1, 2]


@pytest.fixture(scope="module")
def db() -> cantools.database.Database:
    return cantools.database.load_file(str(DBC), strict=True)


def _role(msg: cantools.database.Message, role: str) -> str:
    """The signal whose SigType attribute is ``role`` (the DBC declares it; names are not guessed)."""
    for sig in msg.signals:
        attr = sig.dbc.attributes.get("SigType") if sig.dbc else None
        if attr is not None and attr.definition.choices[attr.value] == role:
            return sig.name
    raise AssertionError(f"{msg.name} declares no {role} signal")


@pytest.fixture(scope="module")
def capture(vcan_run: VcanRun) -> tuple[list[Frame], list[Frame]]:
    """(frames the nodes sent, injected frames) from the candump capture."""
    frames, other = parse_candump(vcan_run.capture.read_text())
    assert not other, f"candump wrote non-frame lines (drops?): {other[:3]}"
    assert frames, f"candump captured nothing; plant said:\n{vcan_run.plant_out[-1500:]}"
    injected_args = {arg for arg, _ in bad_frames()}
    nodes = [f for f in frames if f.cansend not in injected_args]
    injected = [f for f in frames if f.cansend in injected_args]
    vcan_run.stats["captured"] = len(frames)
    vcan_run.stats["injected"] = len(injected)
    return nodes, injected


def _by_id_without_resends(frames: list[Frame]) -> dict[int, list[Frame]]:
    """Frames per id with lockstep resends removed: a resend repeats the previous frame of its id byte for
    byte (same alive counter), a new frame always differs (its counter advanced)."""
    out: dict[int, list[Frame]] = defaultdict(list)
    for f in frames:
        seq = out[f.frame_id]
        if not seq or seq[-1].data != f.data:
            seq.append(f)
    return out


def test_both_nodes_and_the_reference_finish(vcan_run: VcanRun) -> None:
    assert vcan_run.plant_rc == 0, f"plant-emulator exit {vcan_run.plant_rc}:\n{vcan_run.plant_out[-3000:]}"
    assert f"{vcan_run.n_steps} steps" in vcan_run.plant_out and "plant-emulator: done" in vcan_run.plant_out
    assert vcan_run.ecu_rc == 0, f"ecu exit {vcan_run.ecu_rc}:\n{vcan_run.ecu_out[-3000:]}"
    assert f"ecu lockstep: {vcan_run.n_steps} steps" in vcan_run.ecu_out, vcan_run.ecu_out[-3000:]
    assert vcan_run.reference_rc == 0, f"virtual-bus reference failed:\n{vcan_run.reference_out[-3000:]}"


def test_every_captured_frame_decodes_against_the_dbc(capture, db, vcan_run: VcanRun) -> None:
    frames, _ = capture
    decoded = 0
    for f in frames:
        assert f.channel == CHANNEL and not f.extended, f
        msg = db.get_message_by_frame_id(f.frame_id)  # KeyError: an id the DBC does not define
        assert len(f.data) == msg.length, f"{msg.name}: {len(f.data)} bytes on the bus, DBC says {msg.length}"
        values = msg.decode(f.data, decode_choices=True, scaling=True)
        assert set(values) == {s.name for s in msg.signals}
        decoded += 1
    vcan_run.stats["decoded"] = decoded
    resends = len(frames) - sum(len(v) for v in _by_id_without_resends(frames).values())
    vcan_run.stats["resends"] = resends
    assert decoded == len(frames) > 0


def test_counters_advance_and_crcs_verify(capture, db) -> None:
    frames, _ = capture
    for frame_id, seq in _by_id_without_resends(frames).items():
        msg = db.get_message_by_frame_id(frame_id)
        data_id = msg.dbc.attributes["E2EDataID"].value
        counter_sig, crc_sig = _role(msg, "MessageCounter"), _role(msg, "MessageChecksum")
        previous = None
        for i, f in enumerate(seq):
            values = msg.decode(f.data, decode_choices=False)
            assert values[crc_sig] == p11_crc(f.data, data_id), f"{msg.name} frame {i}: CRC does not verify"
            assert e2e_p11_check(bytearray(f.data), data_id), f"{msg.name} frame {i}: autosar-e2e rejects it"
            counter = values[counter_sig]
            assert 0 <= counter <= 14, f"{msg.name} frame {i}: counter {counter} (P11 counts 0..14)"
            if previous is not None:
                assert counter == (previous + 1) % 15, f"{msg.name} frame {i}: counter {previous} -> {counter}"
            previous = counter


def test_each_message_count_matches_its_cycle_time(capture, db, vcan_run: VcanRun) -> None:
    """Lockstep runs n base steps of 1 ms: a message with GenMsgCycleTime T ms is sent at the steps
    k = 0, T, 2T, ... < n; the lockstep markers (no cycle time) once per step."""
    frames, _ = capture
    by_id = _by_id_without_resends(frames)
    counts = {}
    for msg in db.messages:
        cycle_ms = msg.cycle_time or 0
        expected = math.ceil(vcan_run.n_steps / cycle_ms) if cycle_ms else vcan_run.n_steps
        counts[msg.name] = got = len(by_id.get(msg.frame_id, []))
        assert got == expected, f"{msg.name}: {got} frames, expected {expected} (cycle {cycle_ms} ms)"
    vcan_run.stats["per_message"] = counts


def test_ecu_status_shows_the_paper_phase_sequence(capture, db, vcan_run: VcanRun) -> None:
    frames, _ = capture
    status = db.get_message_by_name("ECU_Status")
    seq = _by_id_without_resends(frames)[status.frame_id]
    decoded = [status.decode(f.data, decode_choices=False) for f in seq]
    phases = [int(k) for k, _ in itertools.groupby(d["Phase"] for d in decoded)]
    vcan_run.stats["phases"] = phases
    assert phases == PAPER_PHASES_LAUNCH_AND_ONE_UPSHIFT
    assert decoded[-1]["TargetGear"] == 2  # the upshift went to 2nd
    # the only fault bit: FaultE2E, for the injected ECU_Actuation (a foreign frame on the ECU's own id, which the
    # ECU reports as an intruder), and only after it went on the bus
    others = [s.name for s in status.signals if s.name.startswith("Fault") and s.name != "FaultE2E"]
    assert not any(d[name] for d in decoded for name in others), "an ECU fault bit other than FaultE2E was set"
    actuation = db.get_message_by_name("ECU_Actuation").frame_id
    t_intrusion = min(f.timestamp for f in capture[1] if f.frame_id == actuation)
    e2e_at = [f.timestamp for f, d in zip(seq, decoded, strict=True) if d["FaultE2E"]]
    assert e2e_at, "the foreign ECU_Actuation frame was not reported in ECU_Status.FaultE2E"
    assert min(e2e_at) >= t_intrusion


def test_kpis_equal_the_virtual_bus_run(vcan_run: VcanRun) -> None:
    """Lockstep is deterministic: the vcan run and the one-process virtual-bus run give the same KPIs and
    the same true-state trajectory, bit for bit (also the proof that the injected frames changed nothing)."""
    vcan_kpi = (vcan_run.folder / "report" / "kpi.csv").read_text()
    virtual_kpi = (vcan_run.folder / "virtual" / "kpi.csv").read_text()
    assert vcan_kpi == virtual_kpi, f"vcan:\n{vcan_kpi}\nvirtual:\n{virtual_kpi}"
    rows = [line.split(",") for line in vcan_kpi.splitlines()]
    head, shifts = rows[0], rows[1:]
    assert [r[head.index("name")] for r in shifts] == ["N-1", "1-2"], f"{SCENARIO}: launch and one upshift"
    vcan_run.stats["kpis"] = "; ".join(
        f"{r[0]}: E_d {float(r[head.index('E_d')]):.1f} J, dt {float(r[head.index('dt_engagement')]):.3f} s"
        for r in shifts
    )
    vcan_truth = (vcan_run.folder / "report" / "truth.csv").read_bytes()
    virtual_truth = (vcan_run.folder / "virtual" / "truth.csv").read_bytes()
    assert vcan_truth == virtual_truth, "true-state trajectories differ between vcan and the virtual bus"


def test_injected_bad_frames_are_rejected_and_counted(capture, db, vcan_run: VcanRun) -> None:
    """cansend put an undefined id, a PLANT_Speeds with a wrong CRC (the ECU receives it) and an
    ECU_Actuation with a wrong CRC (the plant receives it) on vcan0 mid-run; each node's exit summary
    counts exactly those, and the run went on (the KPI test shows it was not disturbed)."""
    _, injected = capture
    with pytest.raises(KeyError):
        db.get_message_by_frame_id(UNDEFINED_ID)
    assert vcan_run.injected == [arg for arg, _ in bad_frames()]
    assert vcan_run.injected_while_running, "the run ended before the bad frames were injected"
    assert sorted(f.cansend for f in injected) == sorted(vcan_run.injected), "candump did not see the injection"
    ecu_rows, plant_rows = traffic_rows(vcan_run.ecu_out), traffic_rows(vcan_run.plant_out)
    undefined = {f"{UNDEFINED_ID:#x}": 1}
    assert ecu_rows.get("unknown ids") == undefined, vcan_run.ecu_out[-2500:]
    assert plant_rows.get("unknown ids") == undefined, vcan_run.plant_out[-2500:]
    for rows, bad_message, out in (
        (ecu_rows, "PLANT_Speeds", vcan_run.ecu_out),
        (plant_rows, "ECU_Actuation", vcan_run.plant_out),
    ):
        crc = {name: r["crc"] for name, r in rows.items() if "crc" in r}
        assert crc == {name: int(name == bad_message) for name in crc}, out[-2500:]
        assert all(r["len"] == 0 and r["lost"] == 0 for name, r in rows.items() if "len" in r), out[-2500:]
