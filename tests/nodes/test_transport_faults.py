"""The real ECU and plant in lockstep on the virtual bus with the deterministic transport model: what the
receive policy does with lost frames, judged against the same run without the faults (same one-cycle
transport delay), never against the host's timing.

- 10 ms of lost PLANT_Speeds in mid-slip: below the fault-tolerant time, so no FAULT; the ECU holds its
  outputs for those cycles and the shift completes with its KPIs within 15 % of the nominal run (the lurch
  and the jerk within 15 % of their limits where the nominal run is far inside them).
- 200 ms of every plant frame lost in mid-slip: FAULT once the fault-tolerant time has passed, the clutch
  opened (safe state), no stall, and once the frames are back the ECU re-engages and the drive finishes
  its remaining shifts, pedal pressed throughout.
"""

from __future__ import annotations

import math

import pytest

from ecu import Ecu, load_calibration
from ecu.node import EcuApp
from hilbus.bus.interface import open_bus
from hilbus.contract.signals import Fault, Phase
from hilbus.runtime.transport_model import FaultRule, TransportSpec
from plant_emulator import Plant, load_scenario
from plant_emulator.kpi import PAPER_TABLE_I
from plant_emulator.node import shift_kpis
from tests.ecu.test_closed_loop import JERK_COMFORT
from tests.nodes.pairs import run_lockstep_pair

pytestmark = pytest.mark.slow
DT = 1e-3
RX = load_calibration().rx
NOMINAL = TransportSpec(seed=1, delay_cycles=1)
KPI_FIELDS = ("E_d", "dt_engagement", "dt_shift", "slip_accel_lockup", "omega_e_min", "jerk_peak")


class RecordingEcu:
    """The real controller, recording (t, phase, faults, inputs held) of every cycle it runs."""

    def __init__(self) -> None:
        self.ecu = Ecu.create()
        self.trace: list[tuple[int, Phase, Fault, bool]] = []

    def step(self, m, ages, e2e_error=False, elapsed=1):
        cmd, st = self.ecu.step(m, ages, e2e_error)
        self.trace.append((self.ecu.state.k, st.phase, st.faults, st.inputs_held))
        return cmd, st


def _run(scenario: str, spec: TransportSpec, tag: str):
    plant = Plant.create(clutch="new", scenario=scenario)
    ecu = RecordingEcu()
    n = round(plant.scenario.duration_s / DT)
    pb, eb = open_bus(f"virtual:tf-{tag}"), open_bus(f"virtual:tf-{tag}")
    try:
        pr, er, pn, en = run_lockstep_pair(plant, ecu, pb, eb, n, spec=spec)
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == n, pr.reason
    assert isinstance(en.app, EcuApp)
    return shift_kpis(pn.app), ecu, plant, pn


def _scale(shift: str, field: str, nominal: float) -> float:
    """What 15 % is taken of: the nominal value, but for the two lock-up extremes, which the calibration drives
    towards zero, their limits (a burst that moves a 10 rad/s^2 lurch by 3 rad/s^2 is +30 % of a figure an
    order of magnitude inside its bound): the lurch's half of the paper's (Table I), the jerk's comfort bound."""
    if field == "slip_accel_lockup":
        return max(abs(nominal), 0.5 * PAPER_TABLE_I[shift][2])
    if field == "jerk_peak":
        return max(abs(nominal), JERK_COMFORT)
    return abs(nominal)


@pytest.fixture(scope="module")
def nominal_1_2():
    return _run("launch_1_2", NOMINAL, "nominal-1-2")


def test_a_10_ms_speed_burst_in_mid_slip_holds_and_the_shift_completes(nominal_1_2):
    scenario = load_scenario("launch_1_2_speed_burst")
    ((start, length),) = scenario.transport.rules[0].bursts
    kpis, ecu, plant, _ = _run("launch_1_2_speed_burst", scenario.transport, "burst")
    ref, *_ = nominal_1_2
    phases_in_burst = {ph for k, ph, *_ in ecu.trace if start <= k * DT < start + length}
    assert phases_in_burst == {Phase.SLIPPING_CLOSING}  # the burst is in mid-slip
    assert not any(f & Fault.RX_TIMEOUT for _, _, f, _ in ecu.trace)  # below the fault-tolerant time
    assert all(ph != Phase.FAULT for _, ph, _, _ in ecu.trace)
    held = [k for k, _, _, h in ecu.trace if h]
    # 10 frames lost: ages 1..10 ms, of which those above the hold limit (1.5 ms) hold the outputs
    assert len(held) == round(length / DT) - math.floor(RX.hold_after / DT)
    assert [s.name for s in kpis] == [s.name for s in ref] and all(s.complete and not s.stall for s in kpis)
    for s, r in zip(kpis, ref, strict=True):
        for field in KPI_FIELDS:
            a, b = getattr(s, field), getattr(r, field)
            scale = _scale(s.name, field, b)
            assert abs(a - b) <= 0.15 * scale, f"{s.name} {field}: {a:.4g} with the burst vs {b:.4g} nominal"


MEASUREMENTS = ("PLANT_Speeds", "PLANT_ClutchLoop", "PLANT_Gearbox", "PLANT_Driver")


@pytest.mark.parametrize("lost", ["measurements", "both directions"])
def test_a_200_ms_loss_in_mid_slip_faults_and_the_drive_finishes(lost):
    """Every plant frame lost for 200 ms ("measurements": the ECU's commands still reach the plant, so its
    safe state is what the clutch does), or the whole bus ("both directions": the plant's drivers hold the
    last command, then de-energise). Either way: FAULT after the fault-tolerant time, no stall, recovery."""
    start, length = 10.05, 0.2  # mid-slip of the default drive's 2-3 (first torque 9.96 s, lock-up 10.32 s)
    names = MEASUREMENTS if lost == "measurements" else ("*",)
    spec = TransportSpec(seed=1, delay_cycles=1, rules=tuple(FaultRule(n, bursts=((start, length),)) for n in names))
    kpis, ecu, plant, pn = _run("default", spec, f"loss-{lost.split()[0]}")
    trace = ecu.trace
    first_fault = next(k for k, ph, *_ in trace if ph == Phase.FAULT)
    # the last frames before the loss were received at t = start - dt and handed over one cycle later; the
    # fault-tolerant time is exceeded on the first cycle their age passes it
    t_fault = first_fault * DT
    assert start + RX.fault_time_fast <= t_fault <= start + RX.fault_time_fast + 2 * DT
    assert trace[first_fault - 2][1] == Phase.SLIPPING_CLOSING
    rows = [r for r in pn.recorder.rows if t_fault <= r["t_s"] <= start + length]
    if lost == "measurements":
        # the ECU's safe state reaches the clutch: it opens (no torque through it) before the frames return
        assert max(abs(r["T_c"]) for r in rows[-20:]) < 1.0 and rows[-1]["x_c"] > rows[0]["x_c"]
    else:
        # the plant's drivers: the last command held for the command-loss time, then 0 A (the valve vents)
        events = [
            e
            for e in pn.app.watchdog.events
            if start <= e.t <= start + length + 0.02 and e.detail.startswith("ECU_Actuation")
        ]
        assert [e.kind for e in events] == ["COMMANDS_LATE", "COMMANDS_LOST", "COMMANDS_BACK"]
        # the last ECU_Actuation before the loss is handed over at `start` (one-cycle delay); the drivers
        # de-energise on the first cycle its age passes the command-loss time
        loss = plant.params.watchdog.command_loss_s
        assert events[1].t - start == pytest.approx(loss + DT, abs=1e-6)
    assert not any(e.kind == "STALL" for e in plant.events)
    back = [k for k, ph, *_ in trace if k * DT > start + length and ph != Phase.FAULT]
    assert back, "the ECU never left FAULT"
    n_recovery = round(RX.recovery_time / DT)
    assert back[0] * DT <= start + length + RX.recovery_time + 3 * DT and back[0] * DT >= start + length
    assert len([k for k in back if k < back[0] + n_recovery]) > 0
    assert all(r["pedal"] > 0.3 for r in pn.recorder.rows if start <= r["t_s"] <= back[0] * DT)
    assert ecu.ecu.signals()["fault_episodes"] == 1
    assert [s.name for s in kpis] == ["N-1", "1-2", "2-3", "3-4", "4-5"]
    assert all(s.complete and not s.stall for s in kpis), [(s.name, s.t_lockup) for s in kpis]


def test_the_transport_model_gives_the_same_numbers_run_after_run():
    spec = TransportSpec(
        seed=7,
        delay_cycles=1,
        rules=(
            FaultRule(
                "PLANT_Speeds", drop_probability=0.02, duplicate_probability=0.01, late_probability=0.01, late_cycles=2
            ),
            FaultRule("ECU_Actuation", drop_probability=0.02),
        ),
    )
    a = _run("launch_1_2", spec, "det-a")
    b = _run("launch_1_2", spec, "det-b")
    assert [(s.name, s.E_d, s.t_lockup, s.jerk_peak) for s in a[0]] == [
        (s.name, s.E_d, s.t_lockup, s.jerk_peak) for s in b[0]
    ]
    assert [r["x_c"] for r in a[3].recorder.rows] == [r["x_c"] for r in b[3].recorder.rows]
    assert a[3].receiver.model.counts == b[3].receiver.model.counts
    assert sum(c["dropped_random"] for c in a[3].receiver.model.counts.values()) > 50
