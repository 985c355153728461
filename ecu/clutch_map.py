"""The ECU's nominal clutch characteristic T_c(x_c) and its inverse, shifted by the learned kiss point.

The table is the new clutch's characteristic as calibrated; wear moves the curve along x_c, so the ECU
uses T_nom(x - shift) with shift = (learned kiss) - (table kiss). x_c increasing = clutch opening.
"""

from __future__ import annotations

from dataclasses import dataclass

from ecu.calibration import Clutch
from ecu.lookup import interp


def table_kiss(c: Clutch) -> float:
    """Bearing position of the table where the torque first reaches zero coming from the closed side (m)."""
    for x, t in zip(c.x, c.torque, strict=True):
        if t <= 0.0:
            return x
    return c.x[-1]


def nominal_torque(c: Clutch, x_c: float, shift: float) -> float:
    """Nominal transmitted torque at bearing position x_c (N*m), curve shifted by `shift` metres."""
    return interp(x_c - shift, c.x, c.torque)


def _inverse_table(c: Clutch) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Engaging range of the table as (torque ascending, x): the flat ends are cut to their inner points."""
    pts = list(zip(c.x, c.torque, strict=True))
    while len(pts) > 2 and pts[1][1] == pts[0][1]:
        pts.pop(0)
    while len(pts) > 2 and pts[-2][1] == pts[-1][1]:
        pts.pop()
    pts.reverse()
    return tuple(t for _, t in pts), tuple(x for x, _ in pts)


@dataclass(frozen=True, slots=True)
class InverseMap:
    """Precomputed inverse of the nominal characteristic: position for a torque (pure lookups)."""

    torques: tuple[float, ...]  #: N*m, ascending
    xs: tuple[float, ...]  #: m, matching positions (descending)
    kiss: float  #: m, kiss point of the table

    @classmethod
    def from_clutch(cls, c: Clutch) -> InverseMap:
        torques, xs = _inverse_table(c)
        return cls(torques, xs, table_kiss(c))

    def position(self, torque: float, shift: float) -> float:
        """Bearing position (m) that gives `torque` on the nominal curve shifted by `shift`."""
        return interp(torque, self.torques, self.xs) + shift

    def offset_at(self, torque: float) -> float:
        """How far inside the kiss point (m) the nominal curve reaches `torque` (kiss - x(torque))."""
        return self.kiss - interp(torque, self.torques, self.xs)
