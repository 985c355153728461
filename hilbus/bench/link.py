"""What the bus contract does to the exchanged values, without a bus: the bench's :class:`DbcLink`.

- ``quantize``: every signal takes the value it has after one trip through the DBC (its resolution and
  [min|max], ``Codec.quantize``);
- ``hold``: a message is refreshed only at its GenMsgCycleTime (a 10 ms message every 10th cycle, at
  k = 0, 10, 20, ...) and its last value held in between, starting from the DBC's start values.

With both, an in-process run is what a lockstep bus run must reproduce bit for bit. Even with neither,
the values go through the SI <-> DBC unit conversions of :mod:`hilbus.contract.mapping`; a bench without a
link hands them over untouched.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

from hilbus.contract import mapping
from hilbus.contract.messages import BASE_PERIOD_S, COMMAND_MESSAGES, MEASUREMENT_MESSAGES
from hilbus.contract.signals import Commands, Measurements

Values = dict[str, dict[str, float]]


class _Spec(Protocol):
    @property
    def cycle_time_s(self) -> float | None: ...


class DbcCodec(Protocol):
    """What the link needs of a codec (``hilbus.bus.codec.Codec``): the message specs, quantisation, start values."""

    @property
    def specs(self) -> Mapping[str, _Spec]: ...

    def quantize(self, name: str, signals: Mapping[str, float]) -> dict[str, float]: ...

    def initial_values(self) -> dict[str, dict[str, float]]: ...


class DbcLink:
    """A :class:`~hilbus.bench.hooks.Link` with the DBC's effects (``quantize``, ``hold``) on both directions."""

    def __init__(self, codec: DbcCodec, *, quantize: bool = True, hold: bool = True, dt: float = BASE_PERIOD_S) -> None:
        self.codec, self.quantize, self.hold = codec, quantize, hold
        init = codec.initial_values()
        self._every = {name: self._period(codec, name, dt) for name in (*MEASUREMENT_MESSAGES, *COMMAND_MESSAGES)}
        self._measurements: Values = {name: dict(init[name]) for name in MEASUREMENT_MESSAGES}
        self._commands: Values = {name: dict(init[name]) for name in COMMAND_MESSAGES}

    @staticmethod
    def _period(codec: DbcCodec, name: str, dt: float) -> int:
        cycle = codec.specs[name].cycle_time_s
        if not cycle:
            raise ValueError(f"{name} has no GenMsgCycleTime in the DBC: the link cannot hold it")
        return round(cycle / dt)

    def _pass(self, sent: Values, held: Values, k: int) -> Values:
        for name, values in sent.items():
            if not self.hold or k % self._every[name] == 0:
                held[name] = self.codec.quantize(name, values) if self.quantize else dict(values)
        return held

    def measurements(self, k: int, m: Measurements) -> Measurements:
        """The Measurements the controller receives at cycle ``k``."""
        return mapping.signals_to_measurements(self._pass(mapping.measurements_to_signals(m), self._measurements, k))

    def commands(self, k: int, c: Commands) -> Commands:
        """The Commands the plant receives at cycle ``k``."""
        return mapping.signals_to_commands(self._pass(mapping.commands_to_signals(c), self._commands, k))
