"""Lost inputs without a bus: :class:`HoldOnLoss`, an :class:`~hilbus.bench.hooks.InputModel`.

While :attr:`HoldOnLoss.lost` is set, no frame arrives: the controller works on the last valid sample and
is told its age (the time since it arrived), as the node's receive supervision does with a late message.
All four input groups are lost together and report the same age.
"""

from __future__ import annotations

from hilbus.contract.signals import InputAges, Measurements


class HoldOnLoss:
    """The last valid sample and its age; set :attr:`lost` to drop every input from the next cycle on."""

    def __init__(self) -> None:
        self.lost = False
        self.last: Measurements | None = None
        self.t_last = 0.0

    def receive(self, t: float, m: Measurements) -> tuple[Measurements, InputAges]:
        """``m`` when it arrives (age 0), else the last valid sample aged ``t - t_last`` (a loss at the
        very first cycle still delivers, there being nothing to hold)."""
        if not self.lost or self.last is None:
            self.last, self.t_last = m, t
        age = t - self.t_last
        return self.last, InputAges(age, age, age, age)
