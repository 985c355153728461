"""An ECU process that is not scheduled for a few cycles (a realtime overrun on an ordinary host) and then
computes once, told how many cycles passed. The plant runs on meanwhile with the held commands.

The independent expectation is the plant's true clutch torque: while the clutch is still open in
go-to-slipping, no stall may make the ECU believe the clutch transmits torque (it would start the
engagement early, from too large a slip: on the realtime bench a 2-3 upshift then locked at 181 rad/s^2).
"""

from __future__ import annotations

import dataclasses

from ecu import Ecu, load_calibration
from hilbus.bench import Bench, cycles
from hilbus.contract.signals import FRESH, Commands, EcuStatus, InputAges, Measurements, Phase
from plant_emulator import Plant

STALL_CYCLES = 6  #: the 5-7 ms stalls an ordinary host gives every few seconds (README, realtime)
STALL_EVERY = 25  #: cycles between stalls: several within one go-to-slipping phase (0.3-0.6 s)


def _waiting_calibration():
    """The packaged calibration, but 2nd and 3rd wait in go-to-slipping for the engine to fall on its drag
    to a slip of 88 / 53 rad/s (the shipped one closes them in at once): the window where a stall can be
    mistaken for clutch torque, 0.3-0.45 s per shift."""
    cal = load_calibration(None)
    refs = dataclasses.replace(
        cal.references, slip_ready=(400.0, 88.0, 53.0, 30.0, 13.0), slip_pre=(0.0, 80.0, 45.0, 22.0, 6.5)
    )
    return dataclasses.replace(cal, references=refs)


class StallingEcu:
    """An ``Ecu`` that skips ``STALL_CYCLES`` of every ``STALL_EVERY`` (outputs held, as the plant's drivers
    hold them) and then computes once with ``elapsed`` = the cycles that passed (or 1 if ``tell`` is off)."""

    def __init__(self, tell: bool = True) -> None:
        self.ecu, self.tell = Ecu.create(_waiting_calibration()), tell
        self.k, self.skipped = 0, 0
        self.last: tuple[Commands, EcuStatus] | None = None

    def step(
        self, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False, elapsed: int = 1
    ) -> tuple[Commands, EcuStatus]:
        self.k += 1
        if self.last is not None and self.k % STALL_EVERY < STALL_CYCLES:
            self.skipped += 1
            return self.last
        self.last = self.ecu.step(m, ages, e2e_error, self.skipped + 1 if self.tell else 1)
        self.skipped = 0
        return self.last

    def signals(self):
        return self.ecu.signals()


def _engagement_starts(tell: bool) -> list[tuple[float, float]]:
    """(t, true clutch torque N*m) at each entry into SLIPPING_CLOSING over the first 12 s (launch, 1-2, 2-3)."""
    plant = Plant.create(clutch="new", scenario="default")
    starts: list[tuple[float, float]] = []
    phase = [Phase.STANDBY]

    def watch(step) -> None:
        if step.status.phase == Phase.SLIPPING_CLOSING and phase[0] == Phase.GO_TO_SLIPPING:
            starts.append((step.t, float(step.truth()["T_c"])))
        phase[0] = step.status.phase

    Bench(plant, StallingEcu(tell), observers=[watch]).run(cycles(12.0))
    return starts


def test_stalls_in_go_to_slipping_do_not_start_the_engagement_before_the_clutch_transmits():
    starts = _engagement_starts(tell=True)
    assert len(starts) == 3
    # the ECU sees torque through its estimator's filter: by then the clutch truly transmits some
    assert all(tc > 0.0 for _, tc in starts), starts


def test_the_same_stalls_without_the_elapsed_time_are_mistaken_for_clutch_torque():
    # the sensitivity check of the test above: an ECU that takes each call for one cycle reads the engine's
    # 6 ms of fall on its own drag as deceleration by clutch torque, and starts at least one engagement early
    starts = _engagement_starts(tell=False)
    assert any(tc == 0.0 for _, tc in starts), starts
