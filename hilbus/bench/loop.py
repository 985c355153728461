"""The one in-process closed loop: a plant model and a controller stepped together on the base cycle, no bus.

At cycle k (t_k = plant.t) the plant publishes its Measurements for t_k; they pass the hooks (sensor
model, link, input model: :mod:`hilbus.bench.hooks`); the controller computes Commands from them; the
link carries the commands back and the plant applies them over [t_k, t_k+1); then the observers see
the :class:`~hilbus.bench.hooks.Step`. This is the step ordering of docs/design.md, the same as the
lockstep bus run's, so an in-process run is the reference a bus run is judged against.

Typed on the Protocols of :mod:`hilbus.contract.protocols` only: the bench knows no ECU and no plant,
and the code that creates them (``amt_hil.closed_loop``, the tests) wires them together here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from hilbus.bench.hooks import InputModel, Link, Observer, SensorModel, Step
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.protocols import Controller, PlantModel
from hilbus.contract.signals import FRESH


def cycles(duration_s: float, dt: float = BASE_PERIOD_S) -> int:
    """The number of base cycles in ``duration_s`` seconds (nearest)."""
    return round(duration_s / dt)


class Bench:
    """``plant`` and ``controller`` closed in one process; :meth:`step` runs one cycle, :meth:`run` many.

    ``controller`` may be replaced between cycles (an ECU restarted with the car moving). ``k`` counts
    the cycles run. Without hooks the controller sees the plant's values exactly, always fresh.
    """

    def __init__(
        self,
        plant: PlantModel,
        controller: Controller,
        *,
        dt: float = BASE_PERIOD_S,
        sensors: SensorModel | None = None,
        link: Link | None = None,
        inputs: InputModel | None = None,
        observers: Iterable[Observer] = (),
    ) -> None:
        if not dt > 0.0:
            raise ValueError(f"bench cycle dt={dt} s must be positive")
        self.plant = plant
        self.controller = controller
        self.dt = dt
        self.sensors = sensors
        self.link = link
        self.inputs = inputs
        self.observers: list[Observer] = list(observers)
        self.k = 0

    def step(self) -> Step:
        """One cycle: measurements at t_k through the hooks, one controller step, the plant over one dt."""
        plant, k = self.plant, self.k
        t = plant.t
        m = plant.measurements()
        if self.sensors is not None:
            m = self.sensors(t, m)
        if self.link is not None:
            m = self.link.measurements(k, m)
        ages = FRESH
        if self.inputs is not None:
            m, ages = self.inputs.receive(t, m)
        cmd, status = self.controller.step(m, ages)
        if self.link is not None:
            cmd = self.link.commands(k, cmd)
        plant.step(cmd, self.dt)
        self.k = k + 1
        record = Step(self, k, t, m, ages, cmd, status)
        for observe in self.observers:
            observe(record)
        return record

    def run(self, n: int, until: Callable[[Step], bool] | None = None) -> Step | None:
        """Run ``n`` cycles, or fewer when ``until(step)`` is true after one; returns the last step (None if
        ``n`` is 0)."""
        last = None
        for _ in range(n):
            last = self.step()
            if until is not None and until(last):
                break
        return last
