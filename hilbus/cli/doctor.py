"""``doctor``: probe which CAN buses this host offers and say which one to use and how to get vcan.

Probes: an AF_CAN raw socket (kernel CAN support), the vcan0 interface (present, up), python-can's
host-local ``udp_multicast`` loopback with ``hop_limit=0`` (frames never leave the host), and the CAN
adapters python-can detects (``can.detect_available_configs``, bounded in time: some backends probe
hardware slowly). Also recognises WSL2, containers and CI runners, where vcan is usually missing, and
prints the fix.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import can

from hilbus.bus.interface import free_udp_port, open_bus


@dataclass(frozen=True)
class Probe:
    """One probe result: what was tried, whether it worked, and the detail (error or state)."""

    name: str
    ok: bool
    detail: str


def probe_af_can() -> Probe:
    """Can this kernel open a raw CAN socket (needs CONFIG_CAN + CONFIG_CAN_RAW)?"""
    family = getattr(socket, "AF_CAN", None)
    if family is None:
        return Probe("AF_CAN socket", False, "this Python/OS has no socket.AF_CAN (not Linux?)")
    try:
        with socket.socket(family, socket.SOCK_RAW, socket.CAN_RAW):
            return Probe("AF_CAN socket", True, "kernel CAN_RAW sockets work")
    except OSError as exc:
        return Probe("AF_CAN socket", False, str(exc))


def probe_interface(name: str = "vcan0") -> Probe:
    """Is the CAN interface ``name`` present and administratively up?"""
    base = Path("/sys/class/net") / name
    if not base.exists():
        return Probe(f"{name} interface", False, "not present")
    try:
        flags = int((base / "flags").read_text().strip(), 16)
        kind = (base / "type").read_text().strip()
    except (OSError, ValueError) as exc:
        return Probe(f"{name} interface", False, f"present but unreadable: {exc}")
    if kind != "280":  # ARPHRD_CAN
        return Probe(f"{name} interface", False, f"present but not a CAN interface (type {kind})")
    if not flags & 0x1:  # IFF_UP
        return Probe(f"{name} interface", False, f"present but down: run `sudo ip link set up {name}`")
    return Probe(f"{name} interface", True, "present and up")


def probe_udp_multicast(timeout_s: float = 1.0) -> Probe:
    """Does a host-local udp_multicast frame (hop_limit=0) reach a second bus on a fresh port?"""
    port = free_udp_port()
    a: can.BusABC | None = None
    b: can.BusABC | None = None
    try:
        a = open_bus(f"udp:{port}")  # the same host-local bus the nodes use (hop_limit=0)
        b = open_bus(f"udp:{port}")
        probe = can.Message(arbitration_id=0x7FF, data=b"doctor!!", is_extended_id=False)
        a.send(probe)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = b.recv(timeout=max(0.0, deadline - time.monotonic()))
            if msg is not None and msg.arbitration_id == 0x7FF and bytes(msg.data) == b"doctor!!":
                return Probe("udp_multicast loopback", True, f"works (hop_limit=0, port {port})")
        return Probe("udp_multicast loopback", False, f"no frame came back within {timeout_s} s on port {port}")
    except Exception as exc:  # noqa: BLE001 - report whatever the socket layer says
        return Probe("udp_multicast loopback", False, f"{type(exc).__name__}: {exc}")
    finally:
        for bus in (a, b):
            if bus is not None:
                bus.shutdown()


ADAPTER_TIMEOUT_S = 5.0  #: how long doctor waits for python-can's adapter detection [s]
HOST_LOCAL = frozenset(("virtual", "udp_multicast"))  #: python-can "configs" that are no attached adapter


def detect_adapters(timeout_s: float = ADAPTER_TIMEOUT_S) -> list[dict[str, object]] | None:
    """The attached adapters python-can detects (interface, channel, ...), host-local buses left out;
    None when the detection did not finish within ``timeout_s`` (it runs on in a daemon thread)."""
    box: list[list[dict[str, object]]] = []

    def detect() -> None:
        log = logging.getLogger("can")  # each backend without its driver logs a warning: not doctor's report
        level = log.level
        log.setLevel(logging.CRITICAL + 1)
        try:
            box.append([dict(c) for c in can.detect_available_configs()])
        except Exception:  # noqa: BLE001 - a backend failing to probe is "none from it"
            box.append([])
        finally:
            log.setLevel(level)

    worker = threading.Thread(target=detect, name="doctor-detect", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if not box:
        return None
    return [c for c in box[0] if c.get("interface") not in HOST_LOCAL]


def probe_adapters(timeout_s: float = ADAPTER_TIMEOUT_S) -> Probe:
    """The detected adapters as one probe, each as the ``-i``/``-c`` options that open it."""
    found = detect_adapters(timeout_s)
    if found is None:
        return Probe("CAN adapters (python-can)", False, f"detection did not finish within {timeout_s:g} s")
    if not found:
        return Probe("CAN adapters (python-can)", False, "none detected (drivers of pcan, kvaser, vector, ...)")
    opts = [f"-i {c['interface']} -c {c.get('channel')}" for c in found]
    return Probe("CAN adapters (python-can)", True, "; ".join(opts))


def host_kind() -> list[str]:
    """Which kinds of host this looks like: "wsl2", "container", "ci" (possibly several)."""
    kinds = []
    try:
        if "microsoft" in Path("/proc/version").read_text().lower():
            kinds.append("wsl2")
    except OSError:
        pass
    # systemd-nspawn, podman and LXC set the lower-case ``container`` variable
    if Path("/.dockerenv").exists() or Path("/run/.containerenv").exists() or os.environ.get("container"):  # noqa: SIM112
        kinds.append("container")
    if os.environ.get("CI") or os.environ.get("GITHUB_ACTIONS"):
        kinds.append("ci")
    return kinds


VCAN_FIX = {
    "linux": (
        "sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0"
        "   (or tools/vcan-setup); on Debian/Ubuntu cloud kernels first: "
        "sudo apt-get install linux-modules-extra-$(uname -r)"
    ),
    "wsl2": (
        "WSL2's stock kernel has no vcan: build a custom WSL kernel with CONFIG_CAN=y CONFIG_CAN_RAW=y "
        "CONFIG_CAN_VCAN=y (built in, not as modules) and point .wslconfig `kernel=` at it, "
        "or use tools/vcan-vm"
    ),
    "container": (
        "a container cannot load kernel modules: create vcan0 on the host and run the container "
        "with --network=host, or load vcan on the host and give the container --cap-add=NET_ADMIN "
        "to create vcan0 itself, or use tools/vcan-vm"
    ),
    "ci": (
        "hosted CI runners: `sudo apt-get install linux-modules-extra-$(uname -r) && sudo modprobe vcan` "
        "works on some Ubuntu images only (Azure kernels lack vcan); otherwise run the vcan tests inside "
        "tools/vcan-vm"
    ),
}


def diagnose() -> tuple[list[Probe], list[str]]:
    """Run every probe; return the probes and the advice lines."""
    af_can = probe_af_can()
    vcan = probe_interface("vcan0") if af_can.ok else Probe("vcan0 interface", False, "needs kernel CAN support first")
    udp = probe_udp_multicast()
    adapters = probe_adapters()
    probes = [
        af_can,
        vcan,
        udp,
        adapters,
        Probe(
            "can-utils (candump)",
            shutil.which("candump") is not None,
            shutil.which("candump") or "not installed: apt-get install can-utils",
        ),
    ]
    kinds = host_kind()
    advice: list[str] = []
    if adapters.ok:
        first = adapters.detail.split(";")[0]
        advice.append(f"a real adapter: run both nodes with {first} (opened at the DBC's 1 Mbit/s; -b to change)")
    if vcan.ok:
        advice.append("use --bus vcan0 (SocketCAN; candump vcan0 can watch it)")
    elif udp.ok:
        advice.append(
            "use --bus udp:PORT (host-local udp_multicast, hop_limit=0; pick your own PORT), "
            "or run tools/hil_run.py, which picks a fresh port itself"
        )
    else:
        advice.append("only --bus virtual (one process) is available here; tools/hil_run.py needs udp multicast")
    if not vcan.ok:
        advice.append("to get vcan0:")
        for kind in kinds or ["linux"]:
            advice.append(f"  [{kind}] {VCAN_FIX[kind]}")
        if kinds:
            advice.append(f"  [plain Linux host] {VCAN_FIX['linux']}")
    return probes, advice


def report(probes: list[Probe], advice: list[str]) -> str:
    """Human-readable doctor report (what the ``doctor`` subcommands print)."""
    kinds = host_kind()
    lines = [f"host: {' '.join(os.uname()[0:3:2])}" + (f" ({', '.join(kinds)})" if kinds else "")]
    lines += [f"{'ok ' if p.ok else 'no '} {p.name}: {p.detail}" for p in probes]
    lines += advice
    return "\n".join(lines)


def main() -> int:
    """Print the report; exit 0 when at least one multi-process bus (vcan0 or udp) is usable, else 2."""
    probes, advice = diagnose()
    print(report(probes, advice))
    usable = any(p.ok for p in probes if p.name in ("vcan0 interface", "udp_multicast loopback"))
    return 0 if usable else 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
