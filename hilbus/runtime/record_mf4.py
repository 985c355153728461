"""A step record (truth.csv, ecu.csv) as an ASAM MDF 4 file (asammdf: the ``mf4`` extra), one channel per
column with its unit and comment, on the bus log's time base.

Lockstep: the time axis is ``t_s`` and the header's start time the lockstep epoch, as in a lockstep bus
log (``hilbus.bus.log``: frame stamp = epoch + k ms), so an MDF tool puts the record's samples and the
log's frames on one axis. Realtime: the time axis is ``bus_time_s`` from the first row, which is the
header's start time (wall clock), the base of a realtime log's stamps. The file is made from the CSV
when the run ends, in chunks of :data:`CHUNK_ROWS` rows (memory bounded for a run of any length), so a
run stopped before that still leaves its complete CSV.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np

from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S
from hilbus.runtime.recorder import Column

CHUNK_ROWS = 20_000  #: CSV rows converted at a time


def mf4_missing() -> str | None:
    """Why MF4 records cannot be written here (one line), or None when asammdf is installed."""
    try:
        import asammdf  # noqa: F401
    except ImportError:
        return "MF4 needs asammdf: pip install 'amt-hil[mf4]' (or leave --mf4 out: the CSV is written anyway)"
    return None


def _samples(cells: Sequence[str], kind: str) -> np.ndarray:
    """A column's cells as channel samples: strings as UTF-8 bytes, integers as int64, floats ("" as NaN)."""
    if kind == "s":
        return np.array([c.encode() for c in cells])
    if kind == "i":
        return np.array(cells).astype(np.int64)
    return np.array([c or "nan" for c in cells]).astype(np.float64)


def _axis(wall: Sequence[str], origin: Decimal) -> np.ndarray:
    """Realtime: the wall-clock stamps (to the µs) from ``origin`` in s, subtracted exactly (as floats near
    1.7e9 s they would carry 0.24 µs of rounding)."""
    return np.array([float(Decimal(w) - origin) for w in wall])


def _chunks(path: Path) -> tuple[list[str], Any]:
    f = open(path, newline="")  # noqa: SIM115 (closed by the generator)
    reader = csv.reader(f)
    header = next(reader, [])

    def gen() -> Any:
        with f:
            rows: list[list[str]] = []
            for row in reader:
                rows.append(row)
                if len(rows) == CHUNK_ROWS:
                    yield rows
                    rows = []
            if rows:
                yield rows

    return header, gen()


def write_mf4(
    csv_path: str | Path,
    mf4_path: str | Path,
    columns: Mapping[str, Column],
    kinds: Mapping[str, str],
    *,
    realtime: bool,
    comment: str = "",
) -> int:
    """Write the record ``csv_path`` as ``mf4_path``: units and comments from ``columns`` (a column not in
    it gets none), each column's kind from ``kinds`` ("i", "f", "s": ``recorder.kind_of``; float where not
    given). Returns the number of rows. OSError when a file cannot be read or written."""
    from asammdf import MDF, Signal

    header, chunks = _chunks(Path(csv_path))
    mdf = MDF(version="4.10")
    n, origin = 0, Decimal(0)
    kind = [kinds.get(h, "f") for h in header]
    try:
        for rows in chunks:
            cols = list(zip(*rows, strict=True))
            by_name = dict(zip(header, cols, strict=True))
            if n == 0:
                origin = Decimal(by_name["bus_time_s"][0]) if realtime else Decimal(LOCKSTEP_EPOCH_S)
                mdf.header.start_time = datetime.fromtimestamp(float(origin), UTC)
            time = _axis(by_name["bus_time_s"], origin) if realtime else _samples(by_name["t_s"], "f")
            samples = [_samples(c, k) for c, k in zip(cols, kind, strict=True)]
            if n == 0:
                mdf.append(
                    [_signal(Signal, h, s, time, columns) for h, s in zip(header, samples, strict=True)], comment
                )
            else:
                mdf.extend(0, [(time, None), *[(s, None) for s in samples]])
            n += len(rows)
        if n:
            mdf.save(str(mf4_path), overwrite=True)
    finally:
        mdf.close()
    return n


def _signal(signal: Any, name: str, samples: np.ndarray, time: np.ndarray, columns: Mapping[str, Column]) -> Any:
    col = columns.get(name, Column("", ""))
    encoding = "utf-8" if samples.dtype.kind == "S" else None
    return signal(samples, time, name=name, unit=col.unit, comment=col.comment, encoding=encoding)
