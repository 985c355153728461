"""Deterministic transport-fault model (hilbus.runtime.transport_model): seed, delay, bursts, late frames,
duplicates, per-message independence, drop statistics, spec validation and TOML loading.

Size (over 400 lines): one test per rule of the model's semantics, kept beside each other.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import can
import pytest

from hilbus.bus.codec import Codec
from hilbus.contract.messages import LOCKSTEP_MESSAGES
from hilbus.runtime.transport_model import (
    FaultRule,
    TransportModel,
    TransportSpec,
    TransportSpecError,
    load_transport_spec,
)

ROOT = Path(__file__).resolve().parents[2]
_ECU = Codec("ECU")
ECU_RX = {s.frame_id: name for name, s in _ECU.rx.items() if name not in LOCKSTEP_MESSAGES}
ALL_NAMES = list(_ECU.specs)
SPEEDS = _ECU.specs["PLANT_Speeds"].frame_id
CLUTCH = _ECU.specs["PLANT_ClutchLoop"].frame_id


def frame(fid: int, n: int) -> can.Message:
    """A frame whose payload carries its sequence number n (to follow it through the model)."""
    return can.Message(arbitration_id=fid, data=n.to_bytes(4, "little"), is_extended_id=False)


def seq(msg: can.Message) -> int:
    return int.from_bytes(msg.data[:4], "little")


def model(*rules: FaultRule, seed: int = 0, delay: int = 1, cycle_s: float = 1e-3) -> TransportModel:
    return TransportModel(
        TransportSpec(seed=seed, delay_cycles=delay, rules=rules), ECU_RX, cycle_s, all_names=ALL_NAMES
    )


def run(m: TransportModel, n_cycles: int, ids=(SPEEDS,), extra: int = 10) -> list[tuple[int, int, int]]:
    """One frame per id per cycle (payload = cycle index) for n_cycles, then ``extra`` empty cycles;
    returns (delivery cycle, frame id, sent cycle) in delivery order."""
    out = []
    for k in range(n_cycles + extra):
        frames = [frame(fid, k) for fid in ids] if k < n_cycles else []
        out += [(k, f.arbitration_id, seq(f)) for f in m.deliver(k, frames)]
    return out


def sent_cycles(out, fid=SPEEDS) -> list[int]:
    return [s for _, f, s in out if f == fid]


# --- determinism ------------------------------------------------------------------------------------------

MIXED = (
    FaultRule("PLANT_Speeds", drop_probability=0.2, late_probability=0.1, late_cycles=2, duplicate_probability=0.1),
    FaultRule("*", drop_probability=0.05),
)


def test_same_seed_same_output_twice():
    a = run(model(*MIXED, seed=7), 2000, ids=(SPEEDS, CLUTCH))
    b = run(model(*MIXED, seed=7), 2000, ids=(SPEEDS, CLUTCH))
    assert a == b
    assert len(a) != 2 * 2000  # faults did happen


def test_same_seed_same_output_in_another_process():
    """The streams are seeded from strings (SHA-512 in random), not hash(): another interpreter with another
    PYTHONHASHSEED makes the same decisions."""
    code = (
        "import json\n"
        "import tests.bus.test_transport_model as t\n"
        "print(json.dumps(t.run(t.model(*t.MIXED, seed=7), 500, ids=(t.SPEEDS, t.CLUTCH))))\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True, timeout=120
    )
    theirs = [tuple(x) for x in json.loads(res.stdout.strip().splitlines()[-1])]
    assert theirs == run(model(*MIXED, seed=7), 500, ids=(SPEEDS, CLUTCH))


def test_different_seed_different_drop_pattern():
    rule = FaultRule("PLANT_Speeds", drop_probability=0.3)
    a = set(sent_cycles(run(model(rule, seed=1), 500)))
    b = set(sent_cycles(run(model(rule, seed=2), 500)))
    assert a != b
    assert 0 < len(set(range(500)) - a) < 500 and 0 < len(set(range(500)) - b) < 500


# --- bursts -----------------------------------------------------------------------------------------------


def test_burst_drops_exactly_the_frames_in_the_window():
    # [5.125 s, 5.135 s) on a 1 ms cycle: reception cycles 5125 .. 5134, not 5124 nor 5135
    m = model(FaultRule("PLANT_Speeds", bursts=((5.125, 0.010),)))
    out = run(m, 5200, ids=(SPEEDS, CLUTCH))
    got = set(sent_cycles(out))
    assert set(range(5200)) - got == set(range(5125, 5135))
    assert sent_cycles(out, CLUTCH) == list(range(5200))  # other messages untouched
    c = m.counts["PLANT_Speeds"]
    assert c["dropped_burst"] == 10 and c["dropped_random"] == 0 and c["delivered"] == 5190
    assert m.counts["PLANT_ClutchLoop"]["dropped_burst"] == 0


@pytest.mark.parametrize(
    ("start", "duration", "dropped"),
    [
        (0.005, 0.003, {5, 6, 7}),  # edges on cycle boundaries: start included, end excluded
        (0.0045, 0.001, {5}),  # only cycle 5 (t = 5 ms) lies in [4.5 ms, 5.5 ms)
        (0.0045, 0.0004, set()),  # a window between two cycle times drops nothing
        (0.0, 0.001, {0}),
        (0.0099, 1.0, set(range(10, 20))),
    ],
)
def test_burst_cycle_boundaries(start, duration, dropped):
    out = run(model(FaultRule("*", bursts=((start, duration),))), 20)
    assert set(range(20)) - set(sent_cycles(out)) == dropped


def test_burst_uses_the_given_cycle_time():
    # 10 ms cycle: [0.05, 0.07) holds cycles 5 and 6
    out = run(model(FaultRule("PLANT_Speeds", bursts=((0.05, 0.02),)), cycle_s=1e-2), 10)
    assert set(range(10)) - set(sent_cycles(out)) == {5, 6}


# --- delay ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_frames_appear_delay_cycles_later(delay):
    m = model(delay=delay)
    out = run(m, 50, ids=(SPEEDS, CLUTCH))
    assert all(k == s + delay for k, _, s in out)
    assert [(f, s) for _, f, s in out] == [(f, s) for s in range(50) for f in (SPEEDS, CLUTCH)]
    assert m.pending == 0 and m.counts["PLANT_Speeds"]["delivered"] == 50


def test_default_delay_is_one_cycle_and_frames_are_not_mutated():
    assert TransportSpec().delay_cycles == 1
    m = model(FaultRule("*", duplicate_probability=1.0, late_probability=0.5, late_cycles=2))
    f = can.Message(arbitration_id=SPEEDS, data=bytes([1, 2, 3, 4, 5, 6, 7, 8]), timestamp=12.5)
    assert m.deliver(0, [f]) == []
    out = m.deliver(1, []) + m.deliver(2, []) + m.deliver(3, [])
    assert out[0] is f and out[1] is not f  # original object first, then a copy
    assert out[1].data == f.data and out[1].data is not f.data and out[1].timestamp == 12.5
    assert bytes(f.data) == bytes(range(1, 9)) and f.timestamp == 12.5 and f.arbitration_id == SPEEDS


def test_skipped_cycles_release_what_fell_due_and_time_cannot_go_back():
    m = model(FaultRule("PLANT_Speeds", late_probability=1.0, late_cycles=1), delay=2)
    m.deliver(0, [frame(SPEEDS, 0), frame(CLUTCH, 0)])  # Speeds due 2, late -> 3; ClutchLoop due 2
    m.deliver(1, [frame(CLUTCH, 1)])  # due 3
    out = m.deliver(5, [frame(CLUTCH, 5)])  # 3 and 4 skipped; 5 is due at 7
    assert [(f.arbitration_id, seq(f)) for f in out] == [(SPEEDS, 0), (CLUTCH, 0), (CLUTCH, 1)]
    assert m.pending == 1
    with pytest.raises(ValueError, match="went back"):
        m.deliver(4, [])


# --- late frames ------------------------------------------------------------------------------------------


def test_late_frames_are_overtaken_by_newer_ones():
    m = model(FaultRule("PLANT_Speeds", late_probability=0.2, late_cycles=3), seed=3)
    out = run(m, 1000)
    when = {s: k for k, _, s in out}
    late = {s for s, k in when.items() if k != s + 1}
    assert sorted(when) == list(range(1000))  # nothing lost
    assert all(when[s] == s + 1 + 3 for s in late)  # exactly late_cycles later
    assert len(late) == m.counts["PLANT_Speeds"]["late"] and 100 < len(late) < 300
    order = sent_cycles(out)
    overtaken = [s for s in late if s + 1 not in late and order.index(s + 1) < order.index(s)]
    assert overtaken  # a newer frame came first
    # in one cycle, a late frame (due earlier) is delivered before the frame due now
    for s in late:
        same_cycle = [x for x in order if when[x] == when[s]]
        assert same_cycle == sorted(same_cycle)
        if s + 3 < 1000 and s + 3 not in late:
            assert same_cycle.index(s) < same_cycle.index(s + 3)


def test_late_frame_delivered_before_on_time_frames_of_its_cycle():
    m = model(FaultRule("PLANT_ClutchLoop", late_probability=1.0, late_cycles=2), delay=1)
    m.deliver(0, [frame(CLUTCH, 0)])  # due 1, late -> delivered at 3
    m.deliver(1, [])
    m.deliver(2, [frame(SPEEDS, 2)])  # due 3, on time
    out = m.deliver(3, [])
    assert [(f.arbitration_id, seq(f)) for f in out] == [(CLUTCH, 0), (SPEEDS, 2)]


# --- duplicates -------------------------------------------------------------------------------------------


def test_duplicate_follows_its_original_in_the_same_cycle():
    m = model(FaultRule("PLANT_Speeds", duplicate_probability=1.0), delay=0)
    out = m.deliver(0, [frame(SPEEDS, 1), frame(CLUTCH, 2), frame(SPEEDS, 3)])
    assert [(f.arbitration_id, seq(f)) for f in out] == [
        (SPEEDS, 1),
        (SPEEDS, 1),
        (CLUTCH, 2),
        (SPEEDS, 3),
        (SPEEDS, 3),
    ]
    assert out[0] is not out[1]
    c = m.counts["PLANT_Speeds"]
    assert c["duplicated"] == 2 and c["delivered"] == 4 and c["received"] == 2


def test_random_duplicates_are_adjacent_and_counted():
    m = model(FaultRule("PLANT_Speeds", duplicate_probability=0.25), seed=5)
    out = run(m, 2000)
    order = sent_cycles(out)
    dups = [s for s in range(2000) if order.count(s) == 2]
    assert len(dups) == m.counts["PLANT_Speeds"]["duplicated"] and 400 < len(dups) < 600
    assert all(order[order.index(s) + 1] == s for s in dups)


# --- independence -----------------------------------------------------------------------------------------


def test_other_messages_traffic_does_not_change_this_ones_decisions():
    rules = (
        FaultRule("PLANT_Speeds", drop_probability=0.2, late_probability=0.1, late_cycles=2, duplicate_probability=0.1),
        FaultRule("*", drop_probability=0.1, duplicate_probability=0.05),
    )
    alone = sent_cycles(run(model(*rules, seed=11), 1500, ids=(SPEEDS,)))
    mixed = run(model(*rules, seed=11), 1500, ids=(CLUTCH, SPEEDS, CLUTCH))
    assert sent_cycles(mixed) == alone
    # nor does another probability of the same rule: the late/duplicate decisions stay put
    late = FaultRule("PLANT_Speeds", late_probability=0.1, late_cycles=2)
    late_drop = FaultRule("PLANT_Speeds", late_probability=0.1, late_cycles=2, drop_probability=0.3)
    a, b = run(model(late, seed=4), 800), run(model(late_drop, seed=4), 800)
    assert [x for x in a if x[2] in set(sent_cycles(b))] == b


# --- statistics -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_drop_probability_statistics(seed):
    """10 000 frames at p = 0.1: the drop count is Binomial(n, p), mean np = 1000, sigma = sqrt(np(1-p)) = 30.
    Accept |drops - 1000| <= 4 sigma = 120 (a correct model leaves it with probability ~6e-5 per seed, normal
    approximation; the model is deterministic, so a seed that passes passes forever)."""
    n, p = 10_000, 0.1
    tol = 4 * math.sqrt(n * p * (1 - p))
    assert tol == pytest.approx(120.0)
    m = model(FaultRule("PLANT_Speeds", drop_probability=p), seed=seed)
    out = run(m, n)
    drops = m.counts["PLANT_Speeds"]["dropped_random"]
    assert abs(drops - n * p) <= tol
    assert len(out) == n - drops


def test_probability_one_and_zero_are_exact():
    m = model(FaultRule("PLANT_Speeds", drop_probability=1.0), FaultRule("PLANT_ClutchLoop"))
    out = run(m, 300, ids=(SPEEDS, CLUTCH))
    assert sent_cycles(out) == [] and sent_cycles(out, CLUTCH) == list(range(300))


# --- counters and summary ---------------------------------------------------------------------------------


def test_counts_and_one_line_summary():
    m = model(*MIXED, seed=9)
    run(m, 3000, ids=(SPEEDS, CLUTCH))
    assert m.pending == 0
    for name, c in m.counts.items():
        assert c["received"] == c["dropped_random"] + c["dropped_burst"] + c["delivered"] - c["duplicated"], name
    assert m.counts["PLANT_Speeds"]["received"] == 3000 and m.counts["PLANT_Gearbox"]["received"] == 0
    s = m.summary()
    assert "\n" not in s and "seed 9" in s and "PLANT_Speeds" in s and "duplicated" in s
    assert "no faults injected" in model().summary()


# --- configuration ----------------------------------------------------------------------------------------

WHERE = "scenarios/x.toml"


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        (
            {"rule": [{"message": "A"}, {"message": "B", "drop_probability": 1.5}]},
            "rule[1].drop_probability = 1.5 must be in [0, 1]",
        ),
        ({"sed": 1}, "unknown key 'sed'"),
        ({"seed": True}, "seed = true must be an integer"),
        ({"seed": 1.0}, "seed = 1.0 must be an integer"),
        ({"delay_cycles": -1}, "delay_cycles = -1"),
        ({"delay_cycles": True}, "delay_cycles = true"),
        ({"delay_cycles": 1.5}, "delay_cycles = 1.5"),
        ({"rule": {"message": "A"}}, "[[transport.rule]]"),
        ({"rule": [3]}, "rule[0] = 3 must be a table"),
        ({"rule": [{"message": "A", "drop_prob": 0.1}]}, "rule[0]: unknown key 'drop_prob'"),
        ({"rule": [{"drop_probability": 0.1}]}, "rule[0].message is missing"),
        ({"rule": [{"message": ""}]}, "rule[0].message = ''"),
        ({"rule": [{"message": "A", "drop_probability": math.nan}]}, "rule[0].drop_probability = nan must be a finite"),
        ({"rule": [{"message": "A", "duplicate_probability": math.inf}]}, "duplicate_probability = inf"),
        ({"rule": [{"message": "A", "late_probability": -0.1, "late_cycles": 1}]}, "late_probability = -0.1"),
        ({"rule": [{"message": "A", "duplicate_probability": True}]}, "duplicate_probability = true must be a number"),
        ({"rule": [{"message": "A", "late_probability": 0.1}]}, "rule[0].late_cycles = 0 must be an integer >= 1"),
        ({"rule": [{"message": "A", "late_probability": 0.1, "late_cycles": 1.0}]}, "late_cycles = 1.0"),
        ({"rule": [{"message": "A", "late_cycles": True}]}, "late_cycles = true"),
        ({"rule": [{"message": "A", "bursts": [[1.0, 0.0]]}]}, "rule[0].bursts[0] = [1.0, 0.0]"),
        ({"rule": [{"message": "A", "bursts": [[-1.0, 1.0]]}]}, "bursts[0] = [-1.0, 1.0]"),
        ({"rule": [{"message": "A", "bursts": [[0.0, 1.0], [math.inf, 1.0]]}]}, "bursts[1] = [inf, 1.0]"),
        ({"rule": [{"message": "A", "bursts": [[0.0, 1.0, 2.0]]}]}, "bursts[0]"),
        ({"rule": [{"message": "A", "bursts": [1.0, 2.0]}]}, "bursts[0] = 1.0"),
        ({"rule": [{"message": "A", "bursts": 1.0}]}, "bursts = 1.0"),
        ({"rule": [{"message": "A"}, {"message": "A"}]}, "rule[1].message = 'A' repeats rule[0]"),
    ],
)
def test_bad_spec_is_a_one_line_error_naming_the_key(table, needle):
    with pytest.raises(TransportSpecError) as exc:
        TransportSpec.from_mapping(table, where=WHERE)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"transport in {WHERE}: ") and needle in msg, msg
    assert isinstance(exc.value, ValueError)


def test_spec_not_a_table():
    with pytest.raises(TransportSpecError, match=r"transport in x\.toml: expected a \[transport\] table"):
        TransportSpec.from_mapping(3, where="x.toml")


def test_good_spec_from_mapping():
    spec = TransportSpec.from_mapping(
        {
            "seed": -3,
            "delay_cycles": 0,
            "rule": [
                {"message": "*", "drop_probability": 0, "bursts": [[1, 2], [0.5, 0.25]]},
                {"message": "PLANT_Speeds", "late_probability": 1, "late_cycles": 4, "duplicate_probability": 0.5},
            ],
        },
        where=WHERE,
    )
    assert spec == TransportSpec(
        seed=-3,
        delay_cycles=0,
        rules=(
            FaultRule("*", bursts=((1.0, 2.0), (0.5, 0.25))),
            FaultRule("PLANT_Speeds", late_probability=1.0, late_cycles=4, duplicate_probability=0.5),
        ),
    )
    assert spec.source == WHERE and TransportSpec.from_mapping(spec.to_mapping(), WHERE) == spec
    assert TransportSpec.from_mapping({}, WHERE) == TransportSpec()


def test_rule_for_an_unknown_message_is_an_error_listing_the_names():
    spec = TransportSpec.from_mapping({"rule": [{"message": "PLANT_Sped", "drop_probability": 0.1}]}, WHERE)
    with pytest.raises(TransportSpecError) as exc:
        TransportModel(spec, ECU_RX, all_names=ALL_NAMES)
    msg = str(exc.value)
    assert "\n" not in msg and WHERE in msg and "rule[0].message = 'PLANT_Sped'" in msg
    assert "PLANT_Speeds" in msg and "ECU_Status" in msg and "HIL_Step" not in msg
    # without all_names only the node's own messages are valid
    spec = TransportSpec(rules=(FaultRule("ECU_Status", drop_probability=1.0),))
    with pytest.raises(TransportSpecError, match="'ECU_Status' is not a DBC message"):
        TransportModel(spec, ECU_RX)


def test_rule_for_a_message_the_other_node_receives_is_skipped():
    spec = TransportSpec(rules=(FaultRule("ECU_Status", drop_probability=1.0),))
    m = TransportModel.from_codec(spec, Codec("ECU"))
    assert sent_cycles(run(m, 20)) == list(range(20))
    plant = TransportModel.from_codec(spec, Codec("PLANT"))
    status = Codec("PLANT").rx["ECU_Status"].frame_id
    assert sent_cycles(run(plant, 20, ids=(status,)), status) == []


def test_lockstep_messages_are_left_alone():
    with pytest.raises(TransportSpecError, match="lockstep control message"):
        TransportModel(TransportSpec(rules=(FaultRule("HIL_Step", drop_probability=1.0),)), ECU_RX, all_names=ALL_NAMES)
    m = TransportModel.from_codec(TransportSpec(rules=(FaultRule("*", drop_probability=1.0),)), Codec("ECU"))
    step = _ECU.specs["HIL_Step"].frame_id
    assert sent_cycles(run(m, 5, ids=(step,)), step) == list(range(5))  # only delayed


def test_programmatic_spec_is_validated_and_bad_cycle_time_rejected():
    with pytest.raises(TransportSpecError, match=r"rule\[0\]\.drop_probability = 2\.0 must be in \[0, 1\]"):
        model(FaultRule("PLANT_Speeds", drop_probability=2.0))
    with pytest.raises(TransportSpecError, match="cycle_s = 0"):
        model(cycle_s=0)


# --- TOML -------------------------------------------------------------------------------------------------


def test_load_transport_spec_from_toml(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(
        'name = "ignored by the transport loader"\n'
        "[transport]\nseed = 42\ndelay_cycles = 2\n"
        '[[transport.rule]]\nmessage = "PLANT_Speeds"\nbursts = [[5.125, 0.010]]\n'
        '[[transport.rule]]\nmessage = "*"\ndrop_probability = 0.01\nlate_probability = 0.02\nlate_cycles = 3\n'
    )
    spec = load_transport_spec(p)
    assert spec == TransportSpec(
        seed=42,
        delay_cycles=2,
        rules=(
            FaultRule("PLANT_Speeds", bursts=((5.125, 0.010),)),
            FaultRule("*", drop_probability=0.01, late_probability=0.02, late_cycles=3),
        ),
    )
    assert spec.source == str(p)
    TransportModel.from_codec(spec, Codec("ECU"))


def test_load_transport_spec_errors(tmp_path):
    with pytest.raises(TransportSpecError, match="not found"):
        load_transport_spec(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[transport\n")
    with pytest.raises(TransportSpecError, match="not valid TOML"):
        load_transport_spec(bad)
    none = tmp_path / "none.toml"
    none.write_text("seed = 1\n")
    with pytest.raises(TransportSpecError, match=r"has no \[transport\] table"):
        load_transport_spec(none)
    single = tmp_path / "single.toml"
    single.write_text('[transport]\n[transport.rule]\nmessage = "PLANT_Speeds"\n')
    with pytest.raises(TransportSpecError) as exc:
        load_transport_spec(single)
    assert str(exc.value).startswith(f"transport in {single}: rule must be an array of tables")
    typo = tmp_path / "typo.toml"
    typo.write_text('[transport]\n[[transport.rule]]\nmessage = "PLANT_Speeds"\ndrop_probability = 1.5\n')
    with pytest.raises(TransportSpecError, match=r"rule\[0\]\.drop_probability = 1\.5 must be in \[0, 1\]"):
        load_transport_spec(typo)
