"""The lockstep protocol shared by both nodes: the send schedule per step and the step inbox.

The plant is the time master. At step k it sends the frames due at k (a message with a 10 ms
``GenMsgCycleTime`` on a 1 ms base cycle is due every 10th step), then ``HIL_Step(k)``. The ECU, on
``HIL_Step(k)``, computes exactly once on that step's inputs, sends its frames due at k, then
``HIL_StepAck(k)``. The plant advances only when the ack for k and every ECU frame due at k arrived;
otherwise it resends step k (same bytes) after a timeout, because udp_multicast may lose frames. The
ECU answers a repeated step k by resending its stored step-k frames without recomputing.

Duplicates are recognised by the E2E alive counter: a resent frame carries the counter it had the first
time, so the codec rejects it as ``counter_repeat`` once the original arrived; the inbox checks the
counter again so a frame is never used twice.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

STEP = "HIL_Step"  #: PLANT -> ECU, step index, sent after the plant's frames of that step
STEP_ACK = "HIL_StepAck"  #: ECU -> PLANT, echoes the index, sent after the ECU's frames of that step
LOCKSTEP_MESSAGES = (STEP, STEP_ACK)
BASE_PERIOD_S = 1e-3  #: bus base cycle and plant step [s]
DEFAULT_COUNTER_MODULUS = 15  #: E2E profile 11 alive counter runs 0..14


def step_signal_name(codec: Any, message: str) -> str:
    """The step-index signal of a lockstep message (its one application signal)."""
    spec = {**codec.tx, **codec.rx}[message]
    if len(spec.signals) != 1:
        raise ValueError(f"{message} should carry exactly one step-index signal, has {spec.signals}")
    return spec.signals[0]


@dataclass(frozen=True)
class Schedule:
    """Which cyclic messages are due at base step k: message ``name`` every ``every[name]`` steps."""

    base_period_s: float
    every: Mapping[str, int]

    @classmethod
    def from_specs(cls, specs: Mapping[str, Any], base_period_s: float = BASE_PERIOD_S) -> Schedule:
        """Schedule the cyclic messages of ``specs`` (name -> MessageSpec with ``cycle_time_s``).

        Lockstep-only messages and messages without a positive cycle time are left out.
        """
        every: dict[str, int] = {}
        for name, spec in specs.items():
            cycle = getattr(spec, "cycle_time_s", None)
            if name in LOCKSTEP_MESSAGES or not cycle or cycle <= 0:
                continue
            n = round(cycle / base_period_s)
            if n < 1 or abs(n * base_period_s - cycle) > 1e-9:
                raise ValueError(
                    f"{name}: cycle time {cycle} s is not a multiple of the {base_period_s} s base cycle"
                )
            every[name] = n
        by_id = sorted(every, key=lambda name: specs[name].frame_id)  # send in CAN priority order
        return cls(base_period_s=base_period_s, every={name: every[name] for name in by_id})

    def due(self, k: int) -> list[str]:
        """Names of the messages due at step k, in a fixed order (by frame id, as CAN arbitration would)."""
        return [name for name, n in self.every.items() if k % n == 0]

    def due_since(self, prev: int, k: int) -> list[str]:
        """Messages with a due step in (prev, k]: realtime nodes use it with the clock's deadline index,
        so a skipped deadline (an overrun) delays a 10 ms message to the next cycle instead of dropping it
        or shifting its whole grid."""
        return [name for name, n in self.every.items() if k // n > prev // n]


def counter_newer(counter: int, last: int | None, modulus: int = DEFAULT_COUNTER_MODULUS) -> bool:
    """Is ``counter`` ahead of ``last`` (by 1 .. modulus/2 - 1, modulo ``modulus``)? A repeat is not newer."""
    if last is None:
        return True
    delta = (counter - last) % modulus
    return 0 < delta < modulus // 2


@dataclass
class StepInbox:
    """Frames received for the step being assembled, with counter-based duplicate rejection.

    ``offer`` keeps a decoded frame if its alive counter is newer than the one last committed for its
    message; ``commit`` makes the pending frames the committed ones (call it once per step).
    """

    modulus: int = DEFAULT_COUNTER_MODULUS
    pending: dict[str, Any] = field(default_factory=dict)
    committed_counter: dict[str, int] = field(default_factory=dict)
    duplicates: int = 0

    def offer(self, decoded: Any) -> bool:
        """Keep ``decoded`` (has .name and .counter) if it is newer than the last committed frame."""
        counter = getattr(decoded, "counter", None)
        if counter is not None and not counter_newer(
            counter, self.committed_counter.get(decoded.name), self.modulus
        ):
            self.duplicates += 1
            return False
        self.pending[decoded.name] = decoded
        return True

    def has_all(self, names: Iterable[str]) -> bool:
        """Did a new frame arrive for every message in ``names``?"""
        return all(name in self.pending for name in names)

    def missing(self, names: Iterable[str]) -> list[str]:
        """Messages of ``names`` still without a new frame."""
        return [name for name in names if name not in self.pending]

    def commit(self) -> dict[str, Any]:
        """Hand over the pending frames (name -> decoded) and remember their counters."""
        out, self.pending = self.pending, {}
        for name, decoded in out.items():
            counter = getattr(decoded, "counter", None)
            if counter is not None:
                self.committed_counter[name] = counter
        return out
