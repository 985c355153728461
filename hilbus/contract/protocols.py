"""What a plant model and a controller offer to whoever drives them: the bench, the node runtime, tests.

These are the seams between the rooms. ``plant_emulator.Plant`` is a :class:`PlantModel` and ``ecu.Ecu`` a
:class:`Controller`; neither package imports the other, and both are checked against these Protocols
by mypy where they are used (``hilbus.bench``, the nodes). A stand-in for either (a scripted open-loop
controller, a test double) needs only what is written here. (What the node runtime asks of a whole bus
node is ``hilbus.runtime.app.NodeApp``.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.signals import Commands, EcuStatus, InputAges, Measurements


class PlantEventRecord(Protocol):
    """Something discrete the plant did (a lock-up, a gear engaged, a stall), as KPIs and traces read it."""

    @property
    def t(self) -> float:
        """Plant time of the event [s]."""
        ...

    @property
    def kind(self) -> str:
        """What happened, e.g. ``LOCKUP``, ``GEAR_IN``, ``SHIFT_REQUEST``."""
        ...

    @property
    def detail(self) -> Mapping[str, Any] | str:
        """What it happened with (SI units)."""
        ...


class PlantModel(Protocol):
    """The car as a controller sees it: sensors at time :attr:`t`, commands applied over one cycle."""

    @property
    def t(self) -> float:
        """Plant time [s]."""
        ...

    @property
    def events(self) -> Sequence[PlantEventRecord]:
        """Every discrete event so far, in time order (appended during :meth:`step`)."""
        ...

    def measurements(self) -> Measurements:
        """What the sensors and the driver report at :attr:`t` (SI units)."""
        ...

    def step(self, cmd: Commands, dt: float = BASE_PERIOD_S) -> None:
        """Apply ``cmd`` over [t, t + dt) [s]."""
        ...

    def truth(self) -> Mapping[str, Any]:
        """The true states at :attr:`t` (SI units; values are numbers, flags and a mode name), for KPIs and
        traces; never seen by a controller."""
        ...


class Controller(Protocol):
    """An ECU as its base cycle is called: one call per cycle, measured inputs in, commands out."""

    def step(
        self, m: Measurements, ages: InputAges = ..., e2e_error: bool = ..., elapsed: int = ...
    ) -> tuple[Commands, EcuStatus]:
        """One base cycle on ``m``; ``ages`` says how old each input group is (and, in ``plant_cycle``, the
        plant cycle of the speed sample: the plant's time, which stops while a starved plant pauses the car),
        ``e2e_error`` that the node's end-to-end supervision reports a fault (an input INVALID, a foreign frame,
        rejects), ``elapsed`` how many base cycles of wall time passed since the last call (1, or more when a
        realtime node overran its deadlines)."""
        ...

    def signals(self) -> Mapping[str, Any]:
        """The controller's internal signals after the last step (references, estimates, phase)."""
        ...
