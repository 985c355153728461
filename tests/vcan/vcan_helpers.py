"""Helpers for the real-SocketCAN tests: is vcan0 usable, candump -L parsing, and an E2E oracle.

The E2E check here is written from the AUTOSAR E2E profile 11 description in dbc/amt.dbc (CRC-8 SAE J1850,
polynomial 0x1D, start 0x00, no final XOR, over the 16-bit data id low byte first, then every payload byte
but the CRC byte; DataIDMode BOTH), independently of hilbus.bus.codec, which uses autosar-e2e.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
from dataclasses import dataclass, field
from pathlib import Path

from tests.e2e_oracle import p11_crc

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "amt.dbc"
SCENARIOS = REPO / "plant_emulator" / "data" / "scenarios"
CHANNEL = "vcan0"
SCENARIO = "launch_1_2"  #: launch and one upshift, 8 s
UNDEFINED_ID = 0x5A5  #: an 11-bit id dbc/amt.dbc does not define (the test checks it)

_LINE = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#([0-9A-Fa-f]*)$")


def vcan_problem(channel: str = CHANNEL) -> str | None:
    """Why the real-vcan tests cannot run here, or None when ``channel`` is an up vcan device with can-utils."""
    vm = "run them in a VM with a real vcan0: `tools/vcan-vm -- python3 -m pytest -m vcan tests/vcan`"
    fix = f"create it with `sudo tools/vcan-setup`, or {vm}"
    if not hasattr(socket, "AF_CAN"):
        return f"this Python has no AF_CAN (not Linux?): {vm}"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        return f"the kernel has no SocketCAN ({exc.strerror}): {vm}"
    net = Path("/sys/class/net") / channel
    if not net.exists():
        return f"no {channel} on this host: {fix}"
    if (net / "type").read_text().strip() != "280":  # ARPHRD_CAN
        return f"{channel} is not a CAN device: {fix}"
    if not int((net / "flags").read_text().strip(), 16) & 0x1:  # IFF_UP
        return f"{channel} is down: `sudo ip link set up {channel}`"
    for tool in ("candump", "cansend"):
        if shutil.which(tool) is None:
            return f"{tool} not found: install can-utils (`sudo apt-get install can-utils`)"
    return None


def vcan_required() -> bool:
    """CI sets AMT_HIL_REQUIRE_VCAN=1 inside tools/vcan-vm: there a missing vcan0 fails instead of skipping."""
    return os.environ.get("AMT_HIL_REQUIRE_VCAN", "") not in ("", "0")


@dataclass(frozen=True)
class Frame:
    """One line of ``candump -L``."""

    timestamp: float
    channel: str
    frame_id: int
    extended: bool
    data: bytes

    @property
    def cansend(self) -> str:
        """The frame as cansend/candump write it (``123#DEADBEEF``)."""
        head = f"{self.frame_id:08X}" if self.extended else f"{self.frame_id:03X}"
        return f"{head}#{self.data.hex().upper()}"


def parse_candump(text: str) -> tuple[list[Frame], list[str]]:
    """Frames of a ``candump -L`` capture, and the lines that are not frames (e.g. candump -d's DROPCOUNT)."""
    frames, other = [], []
    for line in text.splitlines():
        m = _LINE.match(line.strip())
        if m is None:
            if line.strip():
                other.append(line.strip())
            continue
        ts, chan, fid, data = m.groups()
        frames.append(Frame(float(ts), chan, int(fid, 16), len(fid) == 8, bytes.fromhex(data)))
    return frames, other


def with_bad_crc(data: bytes, data_id: int) -> bytes:
    """``data`` with byte 0 set to a CRC that is certainly wrong."""
    return bytes([p11_crc(data, data_id) ^ 0xFF]) + bytes(data[1:])


def traffic_rows(node_output: str) -> dict[str, dict[str, int]]:
    """The receive rows of a node's exit summary (``bus traffic of node ...``): name -> column -> count,
    plus ``unknown ids`` -> {hex id: count}."""
    rows: dict[str, dict[str, int]] = {}
    header: list[str] | None = None
    for line in node_output.splitlines():
        words = line.split()
        if words[:2] == ["message", "id"]:
            header = words
            continue
        if line.startswith("unknown ids:"):
            rows["unknown ids"] = {fid: int(n) for fid, n in re.findall(r"(0x[0-9a-f]+)×(\d+)", line)}
            continue
        if header is not None and len(words) >= 3 and words[2] == "rx":
            # an rx row leaves the "sent" column empty: name id dir recv lost jump tmo len crc rep jmp
            columns = [c for c in header if c != "sent"]
            rows[words[0]] = {c: int(v) for c, v in zip(columns[3:], words[3:], strict=False)}
    return rows


@dataclass
class VcanRun:
    """Everything the tests look at, from one run."""

    folder: Path
    n_steps: int
    capture: Path
    ecu_out: str
    plant_out: str
    ecu_rc: int | None
    plant_rc: int | None
    reference_rc: int | None
    reference_out: str
    injected: list[str] = field(default_factory=list)  #: cansend arguments, in order
    injected_while_running: bool = False
    wall_s: float = 0.0
    stats: dict = field(default_factory=dict)  #: filled by the tests, printed in the summary


def bad_frames() -> list[tuple[str, str]]:
    """(cansend argument, what it is) for the frames the run must reject without being disturbed:
    an id the DBC does not define, and a PLANT_Speeds (ECU receives) and an ECU_Actuation (plant
    receives) frame whose E2E CRC is wrong, with the right length."""
    import cantools

    db = cantools.database.load_file(str(DBC), strict=True)
    out = [(f"{UNDEFINED_ID:03X}#DEADBEEF", "undefined id")]
    for name in ("PLANT_Speeds", "ECU_Actuation"):
        msg = db.get_message_by_name(name)
        data = bytes([0, 0x07]) + bytes(range(1, msg.length - 1))  # counter 7, arbitrary payload
        bad = with_bad_crc(data, msg.dbc.attributes["E2EDataID"].value)
        out.append((f"{msg.frame_id:03X}#{bad.hex().upper()}", f"{name} with a wrong CRC"))
    return out
