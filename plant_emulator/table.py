"""Tables inside the kernel's parameter array: how :func:`put_table` stores one (point count, abscissae,
ordinates, each column at its own offset) and how the kernel reads it (piecewise-linear lookup).
The one interpolation of the plant: engine full-load and drag curves, the clutch's degressive release load."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from .jit import jit


def put_table(
    arr: np.ndarray, n_off: int, x_off: int, y_off: int, slots: int, xs: Sequence[float], ys: Sequence[float], what: str
) -> None:
    """Store the table (xs, ys) in ``arr``: its length at ``n_off``, the columns from ``x_off`` and ``y_off``
    (``slots`` places each). ValueError naming ``what`` unless 2..slots points, matching, xs increasing."""
    if len(xs) != len(ys) or not 2 <= len(xs) <= slots:
        raise ValueError(f"{what}: need 2..{slots} points with matching lengths")
    if any(b <= a for a, b in pairwise(xs)):
        raise ValueError(f"{what}: abscissae must increase")
    arr[n_off] = len(xs)
    arr[x_off : x_off + len(xs)] = xs
    arr[y_off : y_off + len(ys)] = ys


@jit
def interp_table(x, p, off_x, off_y, n):
    """Piecewise-linear interpolation in a table stored in ``p``, held constant beyond both ends."""
    if x <= p[off_x]:
        return p[off_y]
    for k in range(1, n):
        x1 = p[off_x + k]
        if x <= x1:
            x0 = p[off_x + k - 1]
            y0 = p[off_y + k - 1]
            return y0 + (p[off_y + k] - y0) * (x - x0) / (x1 - x0)
    return p[off_y + n - 1]


@jit
def interp_table_extended(x, p, off_x, off_y, n):
    """:func:`interp_table`, but beyond the last point the last segment is extended (held below the first)."""
    last = off_x + n - 1
    if x > p[last]:
        slope = (p[off_y + n - 1] - p[off_y + n - 2]) / (p[last] - p[last - 1])
        return p[off_y + n - 1] + slope * (x - p[last])
    return interp_table(x, p, off_x, off_y, n)
