"""A run folder read back: the plant's true states, its events, the KPI rows, the run info and what the
ECU's side of the run left (ecu.csv in-process, the ECU_Status frames of the bus log in a bus run)."""

from __future__ import annotations

import csv
import json
import math
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hilbus.contract.messages import STATUS
from hilbus.contract.signals import Phase

#: the true states the figures use (SI, as the plant writes them)
TRUTH_COLUMNS = ("t_s", "omega_e", "omega_c", "T_e", "T_c", "x_c", "omega_sl", "vehicle_accel", "gear")
#: the ECU signals the figures use, from ecu.csv (every cycle)
ECU_COLUMNS = ("t_s", "phase", "omega_e_ref", "omega_c_ref", "x_c_ref", "T_c_hat", "kiss_estimate")
#: what ECU_Status carries of them (10 ms, DBC resolution)
STATUS_COLUMNS = ("t_s", "phase", "T_c_hat", "kiss_estimate")
LOG_NAMES = ("bus.log", "bus.asc", "bus.blf", "bus.mf4")


class RunDirError(Exception):
    """The folder is no run folder, or a file in it cannot be read (message is one line)."""


@dataclass(frozen=True)
class RunData:
    """One run as its files hold it; arrays keyed by column name, times in s on the plant's time base."""

    folder: Path
    truth: dict[str, np.ndarray]
    ecu: dict[str, np.ndarray]  #: ECU signals available (empty when neither ecu.csv nor a bus log is there)
    ecu_source: str  #: where ``ecu`` came from, for the report ("" if nowhere)
    kpis: list[dict[str, Any]]
    units: dict[str, str]
    events: list[tuple[float, str, str]]
    info: dict[str, Any]  #: runinfo*.json merged, bench first, then plant, then ECU (earlier keys win)
    missing: list[str] = field(default_factory=list)  #: what the run's files do not hold, one line each


BEFORE_S = 0.3  #: a shift's window opens this long before its request (launch: the pedal press) [s]
AFTER_S = 0.6  #: and closes this long after lock-up [s]
UNFINISHED_S = 3.0  #: an unfinished shift: at most this long after its request [s]
Span = tuple[float, float]


def shift_window(kpi: dict[str, Any], next_request: float, t_end: float) -> Span | None:
    """The time span of one shift's figure [s], None for a shift never requested."""
    t0 = kpi["t_request"]
    if not math.isfinite(t0):
        return None
    t1 = kpi["t_lockup"] + AFTER_S if math.isfinite(kpi["t_lockup"]) else t0 + UNFINISHED_S
    return max(0.0, t0 - BEFORE_S), min(t1, next_request, t_end)


def shift_spans(kpis: list[dict[str, Any]], t_end: float = math.inf) -> list[Span | None]:
    """Each KPI row's window (:func:`shift_window`), closed at the next request at the latest."""
    requests = [k["t_request"] for k in kpis]
    out = []
    for i, kpi in enumerate(kpis):
        later = [t for t in requests[i + 1 :] if math.isfinite(t)]
        out.append(shift_window(kpi, min(later, default=math.inf), t_end))
    return out


def _columns(
    path: Path, wanted: tuple[str, ...], spans: list[Span] | None = None, changes: str | None = None
) -> dict[str, np.ndarray]:
    """The ``wanted`` columns present in a CSV file, as float arrays (strings give NaN). With ``spans``, only
    the rows whose t_s lies in one of them, the first and the last row, and every row where the column
    ``changes`` takes a new value: an hour's run is read without holding its 3.6 M rows."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        idx = {name: header.index(name) for name in wanted if name in header}
        cols: dict[str, array[float]] = {name: array("d") for name in idx}
        i_t = header.index("t_s") if "t_s" in header else -1
        i_c = header.index(changes) if changes in header else -1
        last_change, pending = None, None

        def add(cells: list[str]) -> None:
            for name, i in idx.items():
                try:
                    cols[name].append(float(cells[i]))
                except (ValueError, IndexError):
                    cols[name].append(math.nan)

        windows = spans or []
        for n, cells in enumerate(reader):
            if len(cells) < len(header):  # a truncated last row (the run was killed mid-write)
                continue
            changed = i_c >= 0 and cells[i_c] != last_change
            if changed:
                last_change = cells[i_c]
            keep = spans is None or n == 0 or i_t < 0 or (changed and n > 0)
            if not keep:
                t = float(cells[i_t])
                keep = any(a <= t <= b for a, b in windows)
            if keep:
                add(cells)
                pending = None
            else:
                pending = cells
        if pending is not None:
            add(pending)
    return {name: np.asarray(v, dtype=float) for name, v in cols.items()}


def _kpis(folder: Path) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """KPI rows and units: kpi.json (written by plant_emulator), else kpi.csv without units."""
    js = folder / "kpi.json"
    if js.is_file():
        doc = json.loads(js.read_text())
        rows = [{k: (math.nan if v is None else v) for k, v in r.items()} for r in doc["shifts"]]
        return rows, dict(doc.get("units", {}))
    with open(folder / "kpi.csv", newline="") as f:
        rows = [{k: v if k in ("name", "status") else float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return rows, {}


def _events(path: Path) -> list[tuple[float, str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [(float(r["t_s"]), r["kind"], r["detail"]) for r in csv.DictReader(f)]


def _info(folder: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("runinfo.json", "runinfo-plant.json", "runinfo-ecu.json"):
        path = folder / name
        if path.is_file():
            doc = json.loads(path.read_text())
            extra = {**doc.pop("extra", {}), **out.get("extra", {})}
            out = {**doc, **out, "extra": extra}
    return out


def _status_from_log(path: Path, epoch_s: float, dbc_path: Path) -> dict[str, np.ndarray]:
    """ECU_Status frames of a bus log, decoded with the DBC: t_s (timestamp - epoch), phase, T_c_hat [N*m],
    kiss_estimate [m]. A candump -L log is filtered by its text first (only 1 frame in 60 is one)."""
    import can
    import cantools

    from hilbus.contract.mapping import signals_to_status

    db: Any = cantools.database.load_file(str(dbc_path))
    msg_spec = db.get_message_by_name(STATUS)
    tag = f" {msg_spec.frame_id:03X}#"
    rows: list[tuple[float, float, float, float]] = []

    def add(ts: float, data: bytes) -> None:
        values: Any = msg_spec.decode(data, decode_choices=False)
        st = signals_to_status({STATUS: values})
        rows.append((ts - epoch_s, float(int(st.phase)), st.clutch_torque_estimate, st.kiss_point_estimate))

    if path.suffix == ".log":
        with open(path) as f:
            for line in f:
                if tag in line:
                    stamp, _, frame = line.split()[:3]
                    add(float(stamp.strip("()")), bytes.fromhex(frame.split("#", 1)[1]))
    else:  # .asc: absolute times (its reader gives them relative to the log's start by default)
        reader = (
            can.ASCReader(str(path), relative_timestamp=False) if path.suffix == ".asc" else can.LogReader(str(path))
        )
        for msg in reader:
            if msg.arbitration_id == msg_spec.frame_id and not msg.is_extended_id:
                add(msg.timestamp, bytes(msg.data))
    rows.sort()
    arr = np.asarray(rows, dtype=float).reshape(-1, 4)
    return {name: arr[:, i] for i, name in enumerate(STATUS_COLUMNS)}


def _log_epoch(info: dict[str, Any], truth: dict[str, np.ndarray], folder: Path) -> float:
    """What to subtract from a log timestamp to get t_s: the lockstep epoch of the run info, in realtime
    the wall time of truth.csv's first row (bus_time_s), else 0."""
    base = info.get("extra", {}).get("log_time_base") or {}
    if base.get("kind") == "simulated":
        return float(base.get("epoch_s", 0.0))
    if base.get("kind") == "wall":
        wall = _columns(folder / "truth.csv", ("bus_time_s",)).get("bus_time_s")
        if wall is not None and len(wall):
            return float(wall[0] - truth["t_s"][0])
    return 0.0


def _ecu(
    folder: Path, info: dict[str, Any], truth: dict[str, np.ndarray], spans: list[Span]
) -> tuple[dict[str, np.ndarray], str]:
    if (folder / "ecu.csv").is_file():
        ecu = _columns(folder / "ecu.csv", ECU_COLUMNS, spans, changes="kiss_estimate")
        return ecu, "ecu.csv (the ECU's internal signals, every 1 ms cycle)"
    log = next((folder / n for n in LOG_NAMES if (folder / n).is_file()), None)
    if log is None:
        return {}, ""
    from hilbus.bus.codec import DEFAULT_DBC

    dbc = Path(info.get("dbc", {}).get("path") or DEFAULT_DBC)
    dbc = dbc if dbc.is_file() else DEFAULT_DBC
    status = _status_from_log(log, _log_epoch(info, truth, folder), dbc)
    return status, f"{log.name}: ECU_Status frames (every 10 ms, at the DBC's resolution)"


def _missing(ecu: dict[str, np.ndarray], source: str) -> list[str]:
    if not source:
        return ["the ECU's signals (phase, references, T̂_c, kiss-point estimate): no ecu.csv and no bus log"]
    out = []
    if "omega_e_ref" not in ecu:
        out.append(
            "ω_e and ω_c references, x_c reference: not on the bus, and no ecu.csv here (`ecu run --report "
            "DIR` writes them into the plant's report folder; amt-hil and closed_loop --out do)"
        )
    return out


def load_run(folder: str | Path) -> RunData:
    """Read a run folder; RunDirError (one line) when it is none or a file is unreadable."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunDirError(f"{folder}: no such run folder; give the folder a run wrote (truth.csv, kpi.csv, ...)")
    for need in ("truth.csv",):
        if not (folder / need).is_file():
            raise RunDirError(f"{folder}: no {need}: not a run folder (hil_run --out, closed_loop --out)")
    if not (folder / "kpi.json").is_file() and not (folder / "kpi.csv").is_file():
        raise RunDirError(f"{folder}: no kpi.json or kpi.csv: the run did not finish writing its KPIs")
    try:
        kpis, units = _kpis(folder)
        spans = [s for s in shift_spans(kpis) if s is not None]
        truth = _columns(folder / "truth.csv", TRUTH_COLUMNS, spans)
        if "t_s" not in truth or not len(truth["t_s"]):
            raise RunDirError(f"{folder / 'truth.csv'}: no rows or no t_s column")
        info = _info(folder)
        ecu, source = _ecu(folder, info, truth, spans)
        events = _events(folder / "events.csv")
    except (OSError, ValueError, KeyError) as exc:
        raise RunDirError(f"{folder}: cannot read the run's files: {' '.join(str(exc).split())}") from None
    return RunData(folder, truth, ecu, source, kpis, units, events, info, _missing(ecu, source))


def phase_name(value: float) -> str:
    """The ECU phase number as its name (``SLIPPING_CLOSING``), or the number when undefined."""
    n = round(value)
    return Phase(n).name if n in Phase._value2member_map_ else str(n)
