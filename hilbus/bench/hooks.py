"""What the bench lets a caller put between the plant and the controller, and what it reports each cycle.

The hooks, in the order the bench applies them at cycle k (see :mod:`hilbus.bench.loop`):

- :data:`SensorModel`: the plant's Measurements -> what the sensors report (noise, a stuck signal, a lag);
- :class:`Link`: what the bus does to the values on their way (:class:`hilbus.bench.link.DbcLink`: the DBC's
  resolution and the 10 ms messages' refresh/hold), for the measurements and for the commands;
- :class:`InputModel`: what the controller's receive side makes of them (the last valid sample and its age
  while frames are lost, :class:`hilbus.bench.inputs.HoldOnLoss`);
- :data:`Observer`: called after the plant step with a :class:`Step` (KPI recorders, traces, stop conditions).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

from hilbus.contract.protocols import Controller, PlantModel
from hilbus.contract.signals import Commands, EcuStatus, InputAges, Measurements

#: ``(t_k, measurements) -> measurements``: a sensor model on the plant's Measurements at t_k [s]
SensorModel = Callable[[float, Measurements], Measurements]


class Link(Protocol):
    """The transport between the two sides at cycle ``k``: each direction in, what arrives out."""

    def measurements(self, k: int, m: Measurements) -> Measurements:
        """What the controller receives at cycle ``k`` when the plant sends ``m``."""
        ...

    def commands(self, k: int, c: Commands) -> Commands:
        """What the plant receives at cycle ``k`` when the controller sends ``c``."""
        ...


class InputModel(Protocol):
    """The controller's receive side: the sample it works on at ``t`` and how old each input group is."""

    def receive(self, t: float, m: Measurements) -> tuple[Measurements, InputAges]:
        """The sample the controller sees at ``t`` [s] when ``m`` has arrived, with its ages."""
        ...


class StepSource(Protocol):
    """What a :class:`Step` reads lazily from the loop that made it (``hilbus.bench.loop.Bench``)."""

    k: int
    plant: PlantModel
    controller: Controller


class Step:
    """One bench cycle k as it happened: ``t`` = t_k [s]; the controller's inputs (``measurements``, ``ages``),
    its outputs (``commands`` as the plant applied them, ``status``).

    :meth:`truth` (the plant's true states after the step, at t_k+1) and :meth:`signals` (the controller's
    internal signals after its step) are read on the first call, so that a loop nobody watches pays for
    neither; they must be read before the bench runs the next cycle (a :exc:`RuntimeError` says so).
    """

    __slots__ = ("_bench", "_signals", "_truth", "ages", "commands", "k", "measurements", "status", "t")

    def __init__(
        self,
        bench: StepSource,
        k: int,
        t: float,
        measurements: Measurements,
        ages: InputAges,
        commands: Commands,
        status: EcuStatus,
    ) -> None:
        self._bench = bench
        self.k, self.t = k, t
        self.measurements, self.ages = measurements, ages
        self.commands, self.status = commands, status
        self._truth: Mapping[str, Any] | None = None
        self._signals: Mapping[str, Any] | None = None

    def _check_current(self, what: str) -> None:
        if self._bench.k != self.k + 1:
            raise RuntimeError(
                f"Step {self.k}.{what}() read after the bench ran on to cycle {self._bench.k}: "
                "read it in the observer or before the next step"
            )

    def truth(self) -> Mapping[str, Any]:
        """The plant's true states at t_k+1 (after this cycle's step), SI units."""
        if self._truth is None:
            self._check_current("truth")
            self._truth = self._bench.plant.truth()
        return self._truth

    def signals(self) -> Mapping[str, Any]:
        """The controller's internal signals after this cycle's step."""
        if self._signals is None:
            self._check_current("signals")
            self._signals = self._bench.controller.signals()
        return self._signals


#: called with every :class:`Step` right after the plant step
Observer = Callable[[Step], None]
