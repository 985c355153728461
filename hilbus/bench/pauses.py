"""A plant starved of CPU, in process and seeded: :class:`PausingPlant` pauses the car while the bench runs on.

On an ordinary host beside a CPU hog the plant node is not scheduled for a cycle or two thousands of times a
run, and now and then for 5-100 ms (README, "Realtime on an ordinary host"). Without ``--catch-up`` each
skipped cycle is a pause of the car: the plant neither steps nor sends, while the ECU's wall clock runs on
and it sees the last sample grow old. :class:`PausingPlant` plays that on the bench, deterministically: it
is the bench's plant (it skips the steps of a pause) and its input model (the last sample, its age, and the
plant cycle the receive supervision would count from the alive counter of PLANT_Speeds).
"""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.protocols import PlantEventRecord, PlantModel
from hilbus.contract.signals import Commands, InputAges, Measurements

#: beside a CPU hog, bench_realtime's most starved plant: up to 14 000 overruns in a 45 s run, 1 500 of them
#: skipped cycles (the rest are late cycles: ~280/s); its longest stalls 5-100 ms (issue 8; README, the realtime
#: table: "worst node stall")
RUN_S = 45.0  #: s, the default drive those counts are for
OVERRUNS, SKIPPED = 14_000, 1_500


@dataclass(frozen=True)
class PauseProfile:
    """When a starved plant pauses, drawn after each of its steps (probabilities per cycle), and how late its
    frames come. The defaults are the most starved plant of the realtime benchmark: late frames for the
    overruns that skip nothing; of the skipped cycles, the long stalls (1 per 20 s, 52 ms on average) give
    2.6 a second and short skips of 1-3 cycles the other 30."""

    seed: int = 0
    #: 1/s of plant time, frames that come just after the ECU computed (drawn for each new sample)
    late_per_s: float = (OVERRUNS - SKIPPED) / RUN_S
    skip_per_s: float = 15.0  #: 1/s, overruns that skip cycles: 15 * 2 cycles + 2.6 = SKIPPED / RUN_S
    skip_cycles: tuple[int, int] = (1, 3)  #: cycles such an overrun skips (inclusive range)
    pause_per_s: float = 0.05  #: 1/s, stalls of the plant process
    pause_s: tuple[float, float] = (0.005, 0.1)  #: s, their length (uniform)
    count: bool = True  #: the receive side counts plant cycles (False: ``plant_cycle`` None, the ECU's own clock)


class PausingPlant:
    """``plant`` paused after a step as ``profile`` draws it; a :class:`~hilbus.contract.protocols.PlantModel`
    for the bench and its :class:`~hilbus.bench.hooks.InputModel` (pass it as both ``plant`` and ``inputs``).

    ``stepped`` tells whether the last bench cycle stepped the plant (an observer records true states only
    then); ``skipped`` counts the cycles left out, ``pauses`` the pauses."""

    def __init__(self, plant: PlantModel, profile: PauseProfile, dt: float = BASE_PERIOD_S) -> None:
        self.plant, self.profile, self.dt = plant, profile, dt
        self._rng = random.Random(profile.seed)
        self._left = 0  #: cycles of the current pause still to come
        self.steps = self.skipped = self.pauses = 0
        self.stepped = False
        self._calls = 0  #: receive calls: the bench's (the ECU's) wall clock in cycles
        self._seen = -1  #: plant steps at the last fresh sample
        self._last: Measurements | None = None
        self._t_last = 0

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def events(self) -> Sequence[PlantEventRecord]:
        return self.plant.events

    def measurements(self) -> Measurements:
        return self.plant.measurements()

    def truth(self) -> Mapping[str, Any]:
        return self.plant.truth()

    def step(self, cmd: Commands, dt: float = BASE_PERIOD_S) -> None:
        """One bench cycle: a step of the car, unless it is paused (then nothing happens to it)."""
        self.stepped = self._left == 0
        if not self.stepped:
            self._left -= 1
            self.skipped += 1
            return
        self.plant.step(cmd, dt)
        self.steps += 1
        self._left = self._draw()
        self.pauses += self._left > 0

    def _draw(self) -> int:
        """Cycles of the pause after this step (0: none)."""
        p, rng = self.profile, self._rng
        u = rng.random()
        if u < p.skip_per_s * self.dt:
            return rng.randint(*p.skip_cycles)
        if u < (p.skip_per_s + p.pause_per_s) * self.dt:
            return max(1, round(rng.uniform(*p.pause_s) / self.dt))
        return 0

    def receive(self, t: float, m: Measurements) -> tuple[Measurements, InputAges]:
        """The sample the ECU works on: ``m`` when the plant stepped since the last call (a new frame), else
        the last one, aged by the bench cycles since it came; every input group shares the age."""
        new = self.steps != self._seen
        if new and self._last is not None and self._rng.random() < self.profile.late_per_s * self.dt:
            new = False  # it arrives after this cycle's computation: the ECU works on the last one once more
        if new or self._last is None:
            self._last, self._t_last, self._seen = m, self._calls, self.steps
        age = (self._calls - self._t_last) * self.dt
        self._calls += 1
        cycle = self._seen if self.profile.count else None
        return self._last, InputAges(age, age, age, age, cycle)
