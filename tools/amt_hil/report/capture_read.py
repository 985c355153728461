"""A CAN capture read back and decoded with the DBC: a candump ``-L`` log, an .asc, a .blf or an .mf4, written by
this bench (``bus.log`` of a run folder) or by ``candump``/another tool.

Every frame goes through the bench's own receive rule (``hilbus.bus.codec.Codec.decode``, with the codec of
the node that receives it): what passes rebuilds the signals, what fails is counted by the capture-quality
check (:mod:`amt_hil.report.capture_quality`). The rebuilt samples are one row per ``PLANT_Speeds`` frame
(the 1 ms base cycle), holding every message's latest valid value before the next ``PLANT_Speeds`` frame
(in lockstep: all frames of that step), in SI units through ``hilbus.contract.mapping``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from amt_hil.report.capture_quality import QualityCounter
from amt_hil.report.rundir import STATUS_COLUMNS
from hilbus.bus.codec import Codec, Decoded
from hilbus.bus.dbc import DbcError
from hilbus.contract.mapping import signals_to_measurements, signals_to_status
from hilbus.contract.messages import LOCKSTEP_MESSAGES, SPEEDS, STATUS
from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S

CAPTURE_SUFFIXES = (".log", ".asc", ".blf", ".mf4")  #: .mf4: python-can's MF4 reader (the mf4 extra)
#: the bus signals of each 1 ms sample (SI), named as truth.csv names the true states they measure
SAMPLE_COLUMNS = ("t_s", "omega_e", "omega_c", "omega_w", "T_e", "x_c", "p_a", "gear", "synchro", "pedal", "shift")
LOCKSTEP_SPAN_S = 86400.0 * 366  #: a capture whose first stamp lies this close after the lockstep epoch is one


class CaptureError(Exception):
    """The capture cannot be read (message is one line naming the file)."""


@dataclass(frozen=True)
class Capture:
    """A decoded capture: the 1 ms samples, the ECU_Status samples, the quality counts, the time base."""

    path: Path
    samples: dict[str, np.ndarray]  #: SAMPLE_COLUMNS, one row per PLANT_Speeds frame
    status: dict[str, np.ndarray]  #: STATUS_COLUMNS, one row per valid ECU_Status frame
    quality: QualityCounter
    epoch_s: float  #: subtracted from each frame's timestamp to give t_s
    time_base: str  #: how epoch_s was chosen, for the report


def read_frames(path: Path) -> Iterator[can.Message]:
    """The frames of a capture with absolute timestamps (python-can's readers; .asc not relative)."""
    if path.suffix == ".asc":
        return iter(can.ASCReader(str(path), relative_timestamp=False))
    return iter(can.LogReader(str(path)))


def time_base(first_stamp: float) -> tuple[float, str]:
    """What to subtract from the stamps: the lockstep epoch for a lockstep capture (t_s then equals the run's
    own time), else the first frame's stamp (t_s from 0 at the first frame)."""
    if LOCKSTEP_EPOCH_S <= first_stamp < LOCKSTEP_EPOCH_S + LOCKSTEP_SPAN_S:
        return LOCKSTEP_EPOCH_S, f"lockstep: t_s = stamp - {LOCKSTEP_EPOCH_S:.0f} s (2000-01-01T00:00:00Z)"
    return first_stamp, f"t_s = stamp - the first frame's stamp ({first_stamp:.6f} s)"


class _Rebuild:
    """Latest valid values per message; rows emitted per PLANT_Speeds frame (see the module docstring)."""

    def __init__(self, codec: Codec) -> None:
        self.latest = codec.initial_values()
        self.rows: list[tuple[float, ...]] = []
        self.status: list[tuple[float, float, float, float]] = []
        self.pending: float | None = None
        self.epoch = 0.0

    def emit(self) -> None:
        if self.pending is None:
            return
        m = signals_to_measurements(self.latest)
        row = (m.omega_e, m.omega_c, m.omega_w, m.engine_torque, m.x_c, m.p_a, m.gear, int(m.synchro), m.pedal)
        self.rows.append((self.pending - self.epoch, *row, m.shift_request))

    def on(self, d: Decoded) -> None:
        if d.name == SPEEDS:
            self.emit()
            self.pending = d.timestamp
        self.latest[d.name] = d.signals
        if d.name == STATUS:
            st = signals_to_status(self.latest)
            t = d.timestamp - self.epoch
            self.status.append((t, float(int(st.phase)), st.clutch_torque_estimate, st.kiss_point_estimate))


STAMP_DIGITS = 6  #: t_s is rounded to 1 µs, the resolution of candump -L and .asc stamps


def _arrays(rows: list, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Columns by name; t_s to the µs (a float stamp near 1e9 s carries ~0.1 µs of noise)."""
    arr = np.asarray(rows, dtype=float).reshape(-1, len(names))
    arr[:, 0] = np.round(arr[:, 0], STAMP_DIGITS)
    return {name: arr[:, i] for i, name in enumerate(names)}


def _codecs(dbc: Path) -> dict[str, Codec]:
    """The codec of each node by the node whose frames it receives (the peer's)."""
    try:
        ecu, plant = Codec("ECU", dbc), Codec("PLANT", dbc)
    except DbcError as exc:
        raise CaptureError(str(exc)) from None
    return {"PLANT": ecu, "ECU": plant}


def read_capture(path: str | Path, dbc: Path) -> Capture:
    """Decode a capture with the DBC; CaptureError (one line) when it cannot be read."""
    path = Path(path)
    if path.suffix not in CAPTURE_SUFFIXES:
        raise CaptureError(
            f"{path}: unknown capture format {path.suffix!r}; give a candump -L .log, .asc, .blf or .mf4"
        )
    if not path.is_file():
        raise CaptureError(f"{path}: no such capture file")
    by_sender = _codecs(dbc)
    any_codec = by_sender["PLANT"]
    quality = QualityCounter(any_codec.specs)
    rebuild = _Rebuild(any_codec)
    rule = ""
    try:
        for n, msg in enumerate(read_frames(path)):
            if n == 0:
                rebuild.epoch, rule = time_base(msg.timestamp)
            spec = quality.spec_of(msg)
            if spec is None:
                quality.unknown(msg)
                continue
            result = by_sender[spec.sender].decode(msg, sequence=spec.name not in LOCKSTEP_MESSAGES)
            quality.on(spec, msg, result)
            if isinstance(result, Decoded):
                rebuild.on(result)
    except NotImplementedError:
        raise CaptureError(f"{path}: reading MF4 needs asammdf (pip install 'amt-hil[mf4]')") from None
    except (OSError, ValueError, EOFError, can.CanError) as exc:
        raise CaptureError(f"{path}: cannot read the capture: {' '.join(str(exc).split())}") from None
    rebuild.emit()
    if not rebuild.rows:
        raise CaptureError(f"{path}: no valid {SPEEDS} frame: not a capture of this bench's bus (DBC {dbc})")
    samples, status = _arrays(rebuild.rows, SAMPLE_COLUMNS), _arrays(rebuild.status, STATUS_COLUMNS)
    return Capture(path, samples, status, quality, rebuild.epoch, rule)
