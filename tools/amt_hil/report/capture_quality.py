"""What is wrong in a capture, per DBC message: CRC and length failures, E2E alive-counter gaps (frames lost
by the counter, repeats, jumps beyond E2EMaxDeltaCounter), missing cycles and the period's jitter.

Definitions (per message, over its frames in capture order; T its GenMsgCycleTime):

- **CRC / length / range**: the bench's receive rule (``hilbus.bus.codec``) rejected the frame for that;
- **counter lost**: the frames the alive counter says are missing between passed frames (AUTOSAR P11
  OKSOMELOST, ``delta - 1``); a frame failing its CRC is not taken, so the counter shows it lost as well;
- **repeats** (delta 0) and **jumps** (delta > E2EMaxDeltaCounter, size unknown modulo 15);
- **missing cycles**: from the stamps of every frame of the message, whatever its checks gave (a frame
  with a bad CRC still took its slot on the bus): sum over the gaps of round(gap / T) - 1;
- **jitter**: |gap - T| over the gaps, p50 / p99 / max (a missing cycle counts as a jitter of n·T).

Event messages (no cycle time: the lockstep markers) get the counts, not the period figures.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Mapping
from dataclasses import dataclass

import can
import numpy as np

from hilbus.bus.codec import Decoded, Rejected
from hilbus.bus.dbc import MessageSpec


@dataclass(frozen=True)
class MessageQuality:
    """One message's capture-quality figures (times in s; NaN where it has no period or fewer than 2 frames)."""

    name: str
    period_s: float
    frames: int
    crc: int
    length: int
    range: int
    counter_lost: int
    repeats: int
    jumps: int
    missing_cycles: int
    jitter_p50_s: float
    jitter_p99_s: float
    jitter_max_s: float


def gap_figures(stamps: list[float], period_s: float) -> tuple[int, float, float, float]:
    """Missing cycles and the jitter's p50, p99, max [s] of a message's frame stamps (see the module)."""
    if not math.isfinite(period_s) or len(stamps) < 2:
        return 0, math.nan, math.nan, math.nan
    gaps = np.diff(np.asarray(stamps, dtype=float))
    missing = int(np.sum(np.maximum(np.rint(gaps / period_s) - 1, 0)))
    jitter = np.abs(gaps - period_s)
    return missing, float(np.percentile(jitter, 50)), float(np.percentile(jitter, 99)), float(np.max(jitter))


class QualityCounter:
    """Fed every frame of a capture with what the receive rule made of it; :meth:`rows` gives the figures."""

    def __init__(self, specs: Mapping[str, MessageSpec]) -> None:
        self.specs = dict(specs)
        self._by_id = {(s.frame_id, s.is_extended_id): s for s in specs.values()}
        self.stamps: dict[str, list[float]] = defaultdict(list)
        self.rejected: dict[str, Counter[str]] = defaultdict(Counter)
        self.lost: Counter[str] = Counter()
        self.unknown_ids: Counter[int] = Counter()

    def spec_of(self, msg: can.Message) -> MessageSpec | None:
        """The DBC message of a frame, None for an id the DBC does not declare (or an error frame)."""
        if msg.is_error_frame:
            return None
        return self._by_id.get((msg.arbitration_id, bool(msg.is_extended_id)))

    def unknown(self, msg: can.Message) -> None:
        self.unknown_ids[msg.arbitration_id] += 1

    def on(self, spec: MessageSpec, msg: can.Message, result: Decoded | Rejected) -> None:
        self.stamps[spec.name].append(float(msg.timestamp))
        if isinstance(result, Rejected):
            self.rejected[spec.name][result.reason] += 1
        else:
            self.lost[spec.name] += result.lost

    def rows(self) -> list[MessageQuality]:
        """One row per DBC message, in DBC order (a cyclic message never seen has 0 frames)."""
        out = []
        for name, spec in self.specs.items():
            period = spec.cycle_time_s if spec.cycle_time_s else math.nan
            rej = self.rejected[name]
            missing, p50, p99, pmax = gap_figures(self.stamps[name], period)
            out.append(
                MessageQuality(
                    name,
                    period,
                    len(self.stamps[name]),
                    rej["crc"],
                    rej["length"],
                    rej["range"],
                    self.lost[name],
                    rej["counter_repeat"],
                    rej["counter_jump"],
                    missing,
                    p50,
                    p99,
                    pmax,
                )
            )
        return out
