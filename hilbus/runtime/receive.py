"""The receive path both runtimes share: raw frames -> transport model (optional) -> codec -> supervision."""

from __future__ import annotations

from collections.abc import Iterable

import can

from hilbus.bus.codec import Codec, Decoded, Rejected
from hilbus.bus.supervision import RxSupervisor
from hilbus.runtime.transport_model import TransportModel


class Receiver:
    """Checks the frames a node receives in cycle k and accounts for them at time ``now``."""

    def __init__(self, codec: Codec, supervisor: RxSupervisor, model: TransportModel | None = None) -> None:
        self.codec = codec
        self.supervisor = supervisor
        self.model = model

    def take(self, k: int, now: float, frames: Iterable[can.Message]) -> None:
        """Frames received in cycle k: through the transport model (which may hold, drop or repeat them),
        then each checked by the codec and accounted by the supervision at ``now``."""
        if self.model is not None:
            frames = self.model.deliver(k, frames)
        decode, on_frame = self.codec.decode, self.supervisor.on_frame
        for msg in frames:
            on_frame(decode(msg), now)

    def take_decoded(self, k: int, now: float, frames: Iterable[tuple[can.Message, Decoded | Rejected | None]]) -> None:
        """Frames received in cycle k that were decoded as they arrived (``Codec.decode(sequence=False)``):
        only their counter check is left (or the whole decode, for one that failed its range check, whose
        counter the receive rule still takes, or was not decoded). Without a transport model only; with one,
        use :meth:`take`."""
        sequence, decode, on_frame = self.codec.sequence, self.codec.decode, self.supervisor.on_frame
        for msg, pre in frames:
            on_frame(sequence(pre) if isinstance(pre, Decoded) else decode(msg), now)

    def account(self, msg: can.Message, now: float) -> None:
        """A frame outside the data path (unknown id, a message this node does not receive): counted only."""
        self.supervisor.on_frame(self.codec.decode(msg), now)
