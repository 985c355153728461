"""The in-process bench (hilbus.bench) with the small stand-ins of tests/nodes/fakes.py: the cycle order, each
hook where it acts, the DBC link's refresh and hold, lost inputs, the observers, and that the base cycle is
the DBC's fastest message period."""

from __future__ import annotations

import ast
import dataclasses
import sys
from pathlib import Path

import pytest

from hilbus.bench import Bench, DbcLink, HoldOnLoss, Step, cycles
from hilbus.bus.codec import Codec
from hilbus.contract import mapping
from hilbus.contract.messages import BASE_PERIOD_S, DRIVER, MEASUREMENT_MESSAGES
from hilbus.contract.signals import FRESH, Measurements
from tests.nodes.fakes import FakeEcu, FakePlant


class Recorder:
    def __init__(self) -> None:
        self.steps: list[tuple[int, float, dict, Measurements]] = []

    def __call__(self, step: Step) -> None:
        self.steps.append((step.k, step.t, dict(step.truth()), step.measurements))


def test_the_base_cycle_is_the_fastest_message_period_of_the_dbc():
    periods = [s.cycle_time_s for s in Codec("PLANT").specs.values() if s.cycle_time_s]
    assert min(periods) == BASE_PERIOD_S
    assert cycles(45.0) == 45000 and cycles(0.0104) == 10


def test_measurements_at_t_k_commands_over_the_cycle_truth_after_the_step():
    plant, ecu = FakePlant(), FakeEcu()
    sent: list[tuple[float, Measurements]] = []
    seen: list[tuple[int, float, float, bool]] = []

    def tap(t: float, m: Measurements) -> Measurements:
        sent.append((t, m))
        return m

    def observe(step: Step) -> None:
        seen.append((step.k, step.t, step.truth()["omega_e"], plant.last_commands is step.commands))

    Bench(plant, ecu, sensors=tap, observers=[observe]).run(50)
    assert [t for t, _ in sent] == [plant_t for _, plant_t, _, _ in seen] == [k * BASE_PERIOD_S for k in range(50)]
    assert ecu.inputs == [m for _, m in sent] and ecu.ages == [FRESH] * 50  # what the plant published at t_k
    assert all(applied for *_, applied in seen)  # the commands of cycle k, applied
    # the truth after step k is the state the next cycle's measurements come from
    assert [w for _, _, w, _ in seen[:-1]] == [m.omega_e for _, m in sent[1:]]
    assert seen[-1][2] == plant.omega_e and plant.t == pytest.approx(50 * BASE_PERIOD_S)


def test_the_sensor_model_acts_before_the_link_and_the_controller():
    seen: list[float] = []

    def sensors(t: float, m: Measurements) -> Measurements:
        seen.append(t)
        return dataclasses.replace(m, omega_e=m.omega_e + 1000.0)

    ecu = FakeEcu()
    Bench(FakePlant(), ecu, sensors=sensors).run(3)
    assert seen == [0.0, BASE_PERIOD_S, 2 * BASE_PERIOD_S]
    assert ecu.inputs[0].omega_e == FakePlant().measurements().omega_e + 1000.0


def test_the_dbc_link_refreshes_a_10_ms_message_every_10th_cycle_and_holds_it_between():
    codec = Codec("PLANT")
    plant, ecu = FakePlant(), FakeEcu()
    sent: list[Measurements] = []

    def tap(t: float, m: Measurements) -> Measurements:
        sent.append(m)
        return m

    Bench(plant, ecu, sensors=tap, link=DbcLink(codec)).run(35)
    assert round(codec.specs[DRIVER].cycle_time_s / BASE_PERIOD_S) == 10
    for k, m in enumerate(ecu.inputs):
        fresh = mapping.quantize_measurements(sent[k], codec)
        assert (m.omega_e, m.x_c) == (fresh.omega_e, fresh.x_c)  # 1 ms messages: every cycle
        assert m.pedal == mapping.quantize_measurements(sent[k - k % 10], codec).pedal  # 10 ms: held
    assert len({m.pedal for m in ecu.inputs}) == 4  # refreshed at k = 0, 10, 20, 30
    assert ecu.inputs[9].pedal != mapping.quantize_measurements(sent[9], codec).pedal


def test_the_dbc_link_starts_from_the_dbc_start_values():
    link = DbcLink(Codec("PLANT"), quantize=False, hold=True)
    init = Codec("PLANT").initial_values()
    start = mapping.signals_to_measurements({name: init[name] for name in MEASUREMENT_MESSAGES})
    m = link.measurements(3, FakePlant().measurements())  # k = 3: no 10 ms message due yet
    assert (m.pedal, m.gear, m.shift_request) == (start.pedal, start.gear, start.shift_request)


def test_lost_inputs_hold_the_last_sample_and_report_its_age():
    inputs, ecu = HoldOnLoss(), FakeEcu()
    bench = Bench(FakePlant(), ecu, inputs=inputs)
    bench.run(5)
    inputs.lost = True
    bench.run(4)
    inputs.lost = False
    bench.run(1)
    assert ecu.inputs[5:9] == [ecu.inputs[4]] * 4
    assert [a.speeds for a in ecu.ages[4:10]] == pytest.approx([0.0, 1e-3, 2e-3, 3e-3, 4e-3, 0.0])
    assert ecu.ages[9] == FRESH and ecu.inputs[9] != ecu.inputs[4]


def test_run_stops_when_until_holds_and_a_stale_step_refuses_its_truth():
    bench = Bench(FakePlant(), FakeEcu())
    last = bench.run(100, until=lambda step: step.k == 6)
    assert last is not None and last.k == 6 and bench.k == 7
    assert bench.run(0) is None
    first = bench.step()
    bench.step()
    with pytest.raises(RuntimeError, match="read after the bench ran on"):
        first.truth()


def test_a_non_positive_cycle_is_refused():
    with pytest.raises(ValueError, match="must be positive"):
        Bench(FakePlant(), FakeEcu(), dt=0.0)


def test_the_bench_imports_only_the_contract():
    """hilbus.bench is typed on the Protocols: it imports the standard library, itself and hilbus.contract."""
    allowed = ("hilbus.bench", "hilbus.contract", "__future__")
    for path in (Path(__file__).resolve().parents[2] / "hilbus" / "bench").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else ([node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            )
            for name in names:
                ok = name.split(".")[0] in sys.stdlib_module_names or name.startswith(allowed)
                assert ok, f"{path.name} imports {name}"
