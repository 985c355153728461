"""A node's per-step record streamed to CSV: the plant's true states (truth.csv), the ECU's internal
signals (ecu.csv), with an optional MF4 copy made from the CSV when the run ends.

:class:`StepRecorder` writes one row per step: ``step``, ``t_s`` (= step·dt, the simulated time and in
lockstep the bus log's time base), in realtime ``bus_time_s`` (the wall clock, the realtime log's time
base), then the node's fields. Rows go to the file as they come, flushed every ``flush_every`` rows, and
nothing is kept per step, so a realtime run of any length costs no memory and a hard kill loses at most
``flush_every`` rows. A refused write (disk full) is a :class:`hilbus.bus.log.WriteGuard` error: the run
stops at a step boundary, the file ends on its last complete row. The units and comments of the columns
(:class:`Column`) are declared once by the node that owns them and go into the MF4 copy.
"""

from __future__ import annotations

import contextlib
import csv
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import IO, Any

import numpy as np

from hilbus.bus.log import WriteGuard


@dataclass(frozen=True)
class Column:
    """What a recorded column means: its SI unit ("" for a count, flag, enum or string) and a comment."""

    unit: str
    comment: str


#: the columns every record starts with (lockstep: step, t_s; realtime: step, t_s, bus_time_s)
HEAD_COLUMNS: dict[str, Column] = {
    "step": Column("", "base cycle index k of the run (1 ms cycles)"),
    "t_s": Column("s", "simulated time k·dt; lockstep: the bus log's stamp minus the epoch"),
    "bus_time_s": Column("s", "realtime: the wall clock at the step (Unix time), the bus log's time base"),
}

FLUSH_EVERY = 100  #: a record is flushed every this many rows (0.1 s simulated), so a hard kill loses little

#: record floats: 12 significant digits (``%.12g``), 7 orders of magnitude finer than the finest DBC
#: resolution relative to its range (0.125 rpm in 8000 rpm: 1.6e-5) and coarser than the float noise of
#: a time summed over ms steps (2.113999999999878 is written 2.114); every backend writes the same digits,
#: so records still compare byte for byte between backends. Integral floats lose their ".0" (150).
TRUTH_DIGITS = 12
_FLOAT = f"%.{TRUTH_DIGITS}g".__mod__
BUS_TIME_FORMAT = "%.6f"  #: bus_time_s (realtime wall time): to the µs, as candump -L stamps


def csv_cell(value: Any) -> Any:
    """CSV cell: flags as 0/1, enums by value, floats by repr (shortest exact round trip)."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, float):
        return repr(value)
    return value


def _plain(s: str) -> str:
    """A string cell that needs no CSV quoting (else KeyError: the row goes through csv.writer)."""
    if "," in s or '"' in s or "\n" in s or "\r" in s:
        raise KeyError(s)
    return s


#: cell text by exact type, the same as ``_record_cell`` gives through csv.writer
_FAST: dict[type, Any] = {
    float: _FLOAT,
    int: int.__repr__,
    bool: lambda b: "1" if b else "0",
    str: _plain,
}


def _record_cell(value: Any) -> Any:
    """A record cell: floats to :data:`TRUTH_DIGITS` significant digits, the rest as :func:`csv_cell`."""
    return _FLOAT(value) if isinstance(value, float) else csv_cell(value)


def parse_cell(cell: str) -> Any:
    """A record cell back to its value: int, float (to the digits written) or string."""
    for kind in (int, float):
        try:
            return kind(cell)
        except ValueError:
            pass
    return cell


def kind_of(value: Any) -> str:
    """The channel kind of a field from its value: "i" integer (flags, counts, enums), "f" float, "s" string."""
    if isinstance(value, Enum):
        value = value.value
    if isinstance(value, str):
        return "s"
    return "i" if isinstance(value, (bool, int, np.integer)) else "f"


def round_trip(value: Any) -> Any:
    """What a record gives back for ``value`` (floats to TRUTH_DIGITS significant digits)."""
    return parse_cell(str(_record_cell(value)))


class StepRecorder(WriteGuard):
    """One row per step streamed to a CSV file (``path``; None: rows kept in memory only, for tests), and
    with ``mf4`` an MF4 copy written from it on :meth:`close` (:mod:`hilbus.runtime.record_mf4`)."""

    what = "record file"  #: how a refused write names the file ("cannot write {what} {path}")
    declared: Mapping[str, Column] = {}  #: the node's columns (a subclass declares its own), for the MF4 copy

    def __init__(
        self,
        path: str | Path | None,
        realtime: bool,
        *,
        keep_rows: bool | None = None,
        flush_every: int = FLUSH_EVERY,
        columns: Mapping[str, Column] | None = None,
        mf4: str | Path | None = None,
    ) -> None:
        """``keep_rows`` (default: only when there is no file) keeps the rows in memory; ``columns``: the
        units and comments of the node's fields, for the MF4 copy ``mf4`` (default: the class's ``declared``)."""
        self.realtime = realtime
        self.path = Path(path) if path is not None else None
        # the recorder owns the file for the whole run (rows stream in); close() closes it
        self._file: IO[str] | None = open(path, "w", newline="") if path is not None else None  # noqa: SIM115
        self._writer: Any = None
        keep = path is None if keep_rows is None else keep_rows
        self._kept: list[dict[str, Any]] | None = [] if keep else None
        self.flush_every = max(1, flush_every)
        self.n_rows = 0
        self.columns: Mapping[str, Column] = {**HEAD_COLUMNS, **(self.declared if columns is None else columns)}
        self.mf4 = Path(mf4) if mf4 is not None else None
        self.kinds: dict[str, str] = {}  #: each column's channel kind (:func:`kind_of`), from the first row

    @property
    def head_names(self) -> tuple[str, ...]:
        """The columns before the node's fields."""
        return ("step", "t_s", "bus_time_s") if self.realtime else ("step", "t_s")

    def record(self, step: int, t_s: float, fields: Mapping[str, Any], bus_time_s: float | None = None) -> None:
        """Add one row: write it, keep it only if asked to. ``t_s`` should be step·dt (the file gets it to
        TRUTH_DIGITS significant digits, so step·1e-3 is written as its decimal)."""
        if self._kept is not None:
            head = (step, t_s, bus_time_s) if self.realtime else (step, t_s)
            self._kept.append({**dict(zip(self.head_names, head, strict=True)), **fields})
        if self._file is not None:
            try:
                self._write(step, t_s, bus_time_s, fields)
            except OSError as exc:  # disk full, ...: what reached the file stays, the run is asked to stop
                self.failed(f"{self.what} {self.path}", exc)
                self._drop_file()
        self.n_rows += 1

    def _write(self, step: int, t_s: float, bus_time_s: float | None, fields: Mapping[str, Any]) -> None:
        file = self._file
        assert file is not None
        if self._writer is None:
            self._writer = csv.writer(file, lineterminator="\n")
            self._writer.writerow([*self.head_names, *fields])
            head = {"step": "i", "t_s": "f", "bus_time_s": "f"}
            self.kinds = {**{h: head[h] for h in self.head_names}, **{k: kind_of(v) for k, v in fields.items()}}
        cells = [str(step), _FLOAT(t_s)]
        if self.realtime:
            cells.append("" if bus_time_s is None else BUS_TIME_FORMAT % bus_time_s)
        try:  # the common case without csv quoting: ~2x faster than csv.writer over _record_cell
            file.write(",".join(cells + [_FAST[type(v)](v) for v in fields.values()]) + "\n")
        except KeyError:
            self._writer.writerow(cells + [_record_cell(v) for v in fields.values()])
        if (self.n_rows + 1) % self.flush_every == 0:
            file.flush()

    def _drop_file(self) -> None:
        """Close the file after a refused write (its unwritten buffer is lost; the descriptor is released)."""
        file, self._file = self._file, None
        if file is not None:
            with contextlib.suppress(OSError):
                file.close()

    @property
    def rows(self) -> list[dict[str, Any]]:
        """All rows: the kept ones, or read back from the CSV file (floats to the digits written)."""
        if self._kept is not None:
            return self._kept
        if self.path is None:
            raise RuntimeError(f"{type(self).__name__}(keep_rows=False) without a file keeps no rows")
        if self._file is not None:
            self._file.flush()
        with open(self.path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            return [dict(zip(header, map(parse_cell, cells), strict=False)) for cells in reader]

    def close(self) -> None:
        """Flush and close the CSV file (a refused final flush is recorded in ``error``); then the MF4 copy,
        when asked for and the CSV is complete. Safe to call twice."""
        was_open = self._file is not None
        if self._file is not None:
            try:
                self._file.flush()
            except OSError as exc:
                self.failed(f"{self.what} {self.path}", exc)
            self._drop_file()
        if was_open and self.mf4 is not None and self.error is None and self.path is not None and self.kinds:
            from hilbus.runtime.record_mf4 import write_mf4

            try:
                write_mf4(self.path, self.mf4, self.columns, self.kinds, realtime=self.realtime, comment=self.what)
            except OSError as exc:
                self.failed(f"{self.what} {self.mf4}", exc)
            except Exception as exc:  # asammdf's own errors (MdfException, ...): one line, the CSV stays
                self.error = f"cannot write {self.what} {self.mf4}: {' '.join(str(exc).split())}; the CSV is complete"
