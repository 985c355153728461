"""A plant process starved of CPU (realtime beside a CPU hog): its frames come late, it skips cycles and
stalls for 5-100 ms, and each skipped cycle is a pause of the car while the ECU's wall clock runs on
(``hilbus.bench.PausingPlant``, seeded; the most starved plant of the realtime benchmark).

The independent expectations are the same shift on an unstarved plant and the issue's pass criterion for a
realtime run: E_d and the strict engagement time within 10 % of it. The ECU's phase clocks and its estimator
follow the plant cycles of its speed samples (``InputAges.plant_cycle``, counted from the PLANT_Speeds alive
counter); the twin shows that an ECU on its own clock misses that criterion on the same plant.
"""

from __future__ import annotations

import itertools
import math

import pytest

from ecu import Ecu, load_calibration
from hilbus.bench import Bench, PauseProfile, PausingPlant, Step, cycles
from hilbus.bench.pauses import OVERRUNS, RUN_S, SKIPPED
from hilbus.contract.signals import Fault, InputAges, Phase
from plant_emulator import Plant
from plant_emulator.kpi import KpiRecorder, ShiftKpi, shift_kpis
from tests.nodes.fakes import FakeEcu, FakePlant

SCENARIO = "shift_3_4"  #: one 3-4 upshift, 1.6 s: the shift whose E_d halved in the realtime misses
SEEDS = tuple(range(6))  #: the first six seeds, none picked
TOLERANCE = 0.10  #: issue 8's pass criterion for a realtime run (E_d and dt within 10 % of lockstep)
#: the benchmark's most starved plant, with its 5-100 ms stalls made frequent enough for a 1.6 s shift (2 per
#: second instead of 1 per 20 s) and kept under the ECU's 60 ms fault-tolerant time (a fault episode would
#: judge the safe state, not the time base)
PROFILE = PauseProfile(pause_per_s=2.0, pause_s=(0.005, 0.05))


def _run(pauses: PauseProfile | None) -> tuple[list[ShiftKpi], list[float], int]:
    """The scenario on a plant paused by ``pauses`` (None: never): the KPI rows, the true clutch torque at each
    entry into SLIPPING_CLOSING, and the ECU's fault bits seen."""
    plant = Plant.create(clutch="new", scenario=SCENARIO)
    starved = PausingPlant(plant, pauses) if pauses is not None else None
    kpi, starts, phase, faults = KpiRecorder(), [], [Phase.ENGAGED], [0]

    def watch(step: Step) -> None:
        if starved is None or starved.stepped:
            kpi.record(step.truth())
        if step.status.phase == Phase.SLIPPING_CLOSING and phase[0] == Phase.GO_TO_SLIPPING:
            starts.append(float(step.truth()["T_c"]))
        phase[0] = step.status.phase
        faults[0] |= int(step.status.faults)

    n = cycles(plant.scenario.duration_s)
    bench = Bench(starved or plant, Ecu.create(), inputs=starved, observers=[watch])
    bench.run(10 * n, until=lambda _: plant.t >= plant.scenario.duration_s - 0.5e-3)
    return shift_kpis(kpi, plant.events), starts, faults[0]


def _deviation(kpis: list[ShiftKpi], ref: list[ShiftKpi]) -> float:
    """The largest relative deviation of E_d or the strict dt from the reference's, over the shifts."""
    assert [k.name for k in kpis] == [r.name for r in ref]
    return max(
        max(abs(k.E_d / r.E_d - 1.0), abs(k.dt_gear_in / r.dt_gear_in - 1.0)) if k.complete else math.inf
        for k, r in zip(kpis, ref, strict=True)
    )


@pytest.fixture(scope="module")
def reference() -> list[ShiftKpi]:
    kpis, starts, faults = _run(None)
    assert [k.name for k in kpis] == ["3-4"] and kpis[0].complete and faults == 0
    assert starts and all(tc > 0.0 for tc in starts)
    return kpis


@pytest.fixture(scope="module")
def counted() -> list[tuple[list[ShiftKpi], list[float], int]]:
    return [_run(PauseProfile(**{**PROFILE.__dict__, "seed": s})) for s in SEEDS]


@pytest.fixture(scope="module")
def uncounted() -> list[tuple[list[ShiftKpi], list[float], int]]:
    return [_run(PauseProfile(**{**PROFILE.__dict__, "seed": s, "count": False})) for s in SEEDS]


def test_the_model_starves_the_plant_as_the_realtime_benchmark_did():
    plant, ecu = FakePlant(), FakeEcu()
    starved = PausingPlant(plant, PauseProfile(seed=0))
    n = cycles(RUN_S)
    Bench(starved, ecu, inputs=starved).run(n)
    # the realtime figures the profile is drawn from, within the draws' spread: skipped cycles (long stalls and
    # short skips, about 1.6 cycles a draw: 3 sigma of a Poisson count), late frames (one draw per new sample,
    # the overruns that skipped nothing per second of plant time: binomial, 3 sigma)
    assert abs(starved.skipped - SKIPPED) < 3.0 * math.sqrt(1.6 * SKIPPED), starved.skipped
    late = sum(1 for a in ecu.ages if a.speeds > 0.0) - starved.skipped
    p = (OVERRUNS - SKIPPED) / n
    assert abs(late - p * starved.steps) < 3.0 * math.sqrt(starved.steps * p * (1.0 - p)), late
    assert starved.steps + starved.skipped == n and starved.steps == plant.k
    # what the ECU is told: a sample's age grows by a cycle while it repeats and is 0 when a new one comes; its
    # plant cycle is the plant's steps up to it
    for before, now in itertools.pairwise(ecu.ages):
        assert now.plant_cycle is not None and before.plant_cycle is not None
        if now.plant_cycle == before.plant_cycle:
            assert now.speeds == pytest.approx(before.speeds + 1e-3)
        else:
            assert now.plant_cycle > before.plant_cycle and now.speeds == 0.0
    assert ecu.ages[-1].plant_cycle <= starved.steps


def test_a_starved_plant_gives_the_unstarved_shift_within_10_percent(reference, counted):
    for seed, (kpis, starts, faults) in zip(SEEDS, counted, strict=True):
        assert faults == 0, seed
        assert _deviation(kpis, reference) <= TOLERANCE, (seed, kpis)
        # the engagement starts on clutch torque the plant truly transmits, never on a stall read as torque
        assert starts and all(tc > 0.0 for tc in starts), (seed, starts)


def test_the_same_plant_against_the_ecus_own_clock_misses_the_criterion(reference, uncounted):
    # the sensitivity check of the test above: without the plant's cycles the ECU's clock runs on through the
    # pauses and its estimator differentiates over wall time, and the shift leaves the 10 % band
    deviations = [_deviation(kpis, reference) for kpis, _, _ in uncounted]
    assert max(deviations) > TOLERANCE, deviations


def test_a_silent_plant_still_ends_in_the_safe_state_after_the_fault_tolerant_time_of_wall_time():
    # the plant's time stops with its frames, the ECU's deadline monitoring does not: the same sample (plant
    # cycle 0) growing older by a cycle per call reaches FAULT on the first cycle past the 60 ms
    rx = load_calibration().rx
    m = Plant.create(clutch="new", scenario=SCENARIO).measurements()
    ecu = Ecu.create()
    phases = []
    for k in range(100):
        age = k * 1e-3
        _, status = ecu.step(m, InputAges(age, age, age, age, 0))
        phases.append((k, status.phase, bool(status.faults & Fault.RX_TIMEOUT)))
    first = next(k for k, ph, lost in phases if ph == Phase.FAULT)
    assert first == math.floor(rx.fault_time_fast / 1e-3 + 1e-6) + 1
    assert all(lost for k, _, lost in phases[first:]) and phases[0][1] == Phase.ENGAGED
