"""The real ECU and plant as two nodes on python-can ``virtual`` in one process (the ECU in a thread),
full five-upshift scenario in lockstep, against the in-process runner (tools/closed_loop.py order).

What the bus may change is known independently (tests/nodes/reference.py): each signal is quantized to
its DBC resolution, and a 10 ms message is refreshed every 10th step. The lockstep run must equal the
in-process loop with exactly those two effects, bit for bit; how far those effects move the KPIs from
the plain in-process run is then the contract's cost, checked against the 2 % budget.
"""

from __future__ import annotations

import math

import pytest

from ecu import Ecu
from hilbus.bus.interface import open_bus
from plant_emulator import Plant
from plant_emulator.node import shift_kpis, truth_round_trip
from tests.nodes.pairs import run_lockstep_pair
from tests.nodes.reference import run_reference

pytestmark = pytest.mark.slow
KPI_FIELDS = ("E_d", "dt_engagement", "dt_shift", "omega_e_min")  #: energies and times: the issue's 2 % budget
#: instantaneous figures at and after lock-up: d(omega_sl)/dt at t-bar reacts to a fraction of a N*m of
#: clutch torque (J_e = 0.2 kg m^2: 0.2 N*m -> 1 rad/s^2), so the DBC's 0.125 rpm speed resolution, seen
#: through the estimator's derivative (eq. 24), moves it by a few percent; measured and bounded apart
INSTANT_FIELDS = ("slip_accel_lockup", "jerk_peak")
INSTANT_BUDGET = 0.10


@pytest.fixture(scope="module")
def bus_run(tmp_path_factory):
    """One lockstep run of the default scenario on the virtual bus (true states + KPIs)."""
    folder = tmp_path_factory.mktemp("virtual-default")
    plant = Plant.create(clutch="new", scenario="default")
    n = round(plant.scenario.duration_s / 1e-3)
    pb, eb = open_bus("virtual:closed-loop"), open_bus("virtual:closed-loop")
    try:
        pr, er, pn, en = run_lockstep_pair(plant, Ecu.create(), pb, eb, n, csv_path=folder / "truth.csv")
    finally:
        pb.shutdown(), eb.shutdown()
    assert pr.exit_code == 0 and pr.steps == n, pr.reason
    return pn, shift_kpis(pn.app)


@pytest.fixture(scope="module")
def plain():
    return run_reference("default")


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-9)


def test_bus_run_equals_in_process_with_the_contracts_effects(bus_run):
    pn, kpis = bus_run
    ref = run_reference("default", quantize=True, hold=True)
    rows = pn.recorder.rows
    assert len(rows) == len(ref.truth)
    # the rows come back from truth.csv, to its 12 significant digits (hilbus.runtime.recorder.TRUTH_DIGITS)
    for k in (0, 1, 2, len(rows) // 2, len(rows) - 1):
        want = {key: truth_round_trip(v) for key, v in ref.truth[k].items()}
        assert {key: rows[k][key] for key in ref.truth[k]} == want, f"step {k}"
    assert all(
        r["omega_e"] == truth_round_trip(t["omega_e"]) and r["x_c"] == truth_round_trip(t["x_c"])
        for r, t in zip(rows, ref.truth, strict=True)
    )
    assert [(s.name, s.E_d, s.t_lockup) for s in kpis] == [(s.name, s.E_d, s.t_lockup) for s in ref.kpis]


def test_five_upshift_scenario_completes_over_the_bus(bus_run):
    _, kpis = bus_run
    assert [s.name for s in kpis] == ["N-1", "1-2", "2-3", "3-4", "4-5"]
    assert all(s.complete and not s.stall for s in kpis)


def test_quantization_alone_costs_well_under_the_budget(plain):
    """The DBC resolutions (hilbus.contract.mapping quantization, every message every step) versus no bus."""
    quant = run_reference("default", quantize=True)
    for q, p in zip(quant.kpis, plain.kpis, strict=True):
        for field in KPI_FIELDS:
            a, b = getattr(q, field), getattr(p, field)
            if math.isfinite(b) and abs(b) > 1e-3:
                assert _rel(a, b) <= 0.02, f"{p.name} {field}: {a} vs {b}"


def _worst(kpis, ref, fields):
    out = []
    for s, p in zip(kpis, ref, strict=True):
        for field in fields:
            a, b = getattr(s, field), getattr(p, field)
            if math.isfinite(b) and abs(b) > 1.0 if field == "E_d" else math.isfinite(b):
                out.append((_rel(a, b), f"{p.name} {field}: bus {a:.4g} vs in-process {b:.4g}"))
    return sorted(out, reverse=True)


def test_bus_kpis_within_2_percent_of_the_in_process_runner(bus_run, plain):
    _, kpis = bus_run
    worst = _worst(kpis, plain.kpis, KPI_FIELDS)
    assert worst[0][0] <= 0.02, "; ".join(w for _, w in worst[:4])


def test_bus_cost_on_the_lockup_figures_is_bounded(bus_run, plain):
    _, kpis = bus_run
    worst = _worst(kpis, plain.kpis, INSTANT_FIELDS)
    print("bus cost on |dw_sl(t-)| and jerk:", "; ".join(f"{r:.1%} {w}" for r, w in worst[:3]))
    assert worst[0][0] <= INSTANT_BUDGET, "; ".join(w for _, w in worst[:4])
