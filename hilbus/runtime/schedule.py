"""Which cyclic messages a node sends at base cycle k: each at its DBC ``GenMsgCycleTime``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from hilbus.bus.dbc import MessageSpec
from hilbus.contract.messages import BASE_PERIOD_S


@dataclass(frozen=True)
class Schedule:
    """Message ``name`` is due every ``every[name]`` base cycles (in CAN priority order)."""

    base_period_s: float
    every: Mapping[str, int]

    @classmethod
    def from_specs(cls, specs: Mapping[str, MessageSpec], base_period_s: float = BASE_PERIOD_S) -> Schedule:
        """Schedule the cyclic messages of ``specs`` (name -> MessageSpec); messages without a positive
        cycle time (the lockstep markers) are left out."""
        every: dict[str, int] = {}
        for name, spec in specs.items():
            cycle = spec.cycle_time_s
            if not cycle or cycle <= 0:
                continue
            n = round(cycle / base_period_s)
            if n < 1 or abs(n * base_period_s - cycle) > 1e-9:
                raise ValueError(f"{name}: cycle time {cycle} s is not a multiple of the {base_period_s} s base cycle")
            every[name] = n
        by_id = sorted(every, key=lambda name: specs[name].frame_id)  # send in CAN priority order
        return cls(base_period_s=base_period_s, every={name: every[name] for name in by_id})

    def due(self, k: int) -> list[str]:
        """Names of the messages due at cycle k, in a fixed order (by frame id, as CAN arbitration would)."""
        return [name for name, n in self.every.items() if k % n == 0]

    def due_since(self, prev: int, k: int) -> list[str]:
        """Messages with a due cycle in (prev, k]: a realtime node that skipped deadlines (an overrun) sends
        a 10 ms message on the next cycle instead of dropping it or shifting its whole grid."""
        return [name for name, n in self.every.items() if k // n > prev // n]
