"""Opening a python-can bus from a short spec string (``vcan0``, ``udp:PORT``, ``virtual``, ``pcan:PCAN_USBBUS1``).

The host-local udp bus is python-can's ``udp_multicast`` with ``hop_limit=0`` always (its default TTL of 1
puts frames on the local network); every failure becomes a :class:`BusUnavailable` whose text is one line
saying what failed and how to fix it.
"""

from __future__ import annotations

import ipaddress
import re
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

UDP_GROUP_IPV4 = "239.74.163.2"  #: python-can's default IPv4 group; host-local because hop_limit is 0
UDP_DEFAULT_PORT = 43113  #: python-can's default port (what can_logger/cantools use without --bus-kwargs)
VIRTUAL_DEFAULT_CHANNEL = "amt-hil"
_SOCKETCAN_RE = re.compile(r"^(v?can|vxcan)\d+$")
_BUS_KWARG_RE = re.compile(r"^(?P<name>[_a-zA-Z][_a-zA-Z0-9]*)=(?P<value>\S*)$")  #: as python-can's --bus-kwargs
#: buses whose bitrate is not the bench's to set: host-local ones have none, a SocketCAN link's is set by `ip link`
NO_BITRATE = frozenset(("virtual", "udp_multicast", "socketcan"))
_VCAN_FIX = "sudo modprobe vcan && sudo ip link add dev {ch} type vcan && sudo ip link set up {ch}"


class BusUnavailable(Exception):
    """The bus cannot be opened; ``str()`` is one line: what failed and how to fix it."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))


@dataclass(frozen=True, slots=True)
class BusSpec:
    """A parsed bus spec: the python-can interface, channel and extra constructor options."""

    interface: str | None  #: python-can interface name; None = python-can config
    channel: str | None
    options: tuple[tuple[str, Any], ...] = ()
    text: str = ""  #: the spec as given

    @property
    def kwargs(self) -> dict[str, Any]:
        """The extra constructor options as keyword arguments."""
        return dict(self.options)

    def describe(self) -> str:
        """One-line human description, e.g. ``udp_multicast 239.74.163.2 port=50001 hop_limit=0``."""
        if self.interface is None:
            return "python-can configuration (can.ini/~/.canrc, CAN_INTERFACE/CAN_CHANNEL)"
        extra = " ".join(f"{k}={v}" for k, v in self.options)
        return " ".join(p for p in (self.interface, str(self.channel or ""), extra) if p)


def _udp_spec(text: str, rest: str) -> BusSpec:
    """``udp``, ``udp:PORT``, ``udp:GROUP:PORT`` or ``udp:[IPv6-GROUP]:PORT``."""
    group, port_text = UDP_GROUP_IPV4, ""
    if rest.startswith("["):
        end = rest.find("]")
        if end < 0:
            raise BusUnavailable(f"bad bus spec {text!r}: an IPv6 group goes in brackets, e.g. udp:[ff11::1]:50000")
        group, port_text = rest[1:end], rest[end + 1 :].lstrip(":")
    elif rest.isdigit() or rest == "":
        port_text = rest
    else:
        group, _, port_text = rest.partition(":")
    try:
        addr = ipaddress.ip_address(group)
    except ValueError:
        raise BusUnavailable(
            f"bad bus spec {text!r}: {group!r} is not an IP multicast group; use udp, udp:PORT or udp:GROUP:PORT"
        ) from None
    if not addr.is_multicast:
        raise BusUnavailable(f"bad bus spec {text!r}: {group} is not a multicast address (e.g. {UDP_GROUP_IPV4})")
    port = UDP_DEFAULT_PORT
    if port_text:
        if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
            raise BusUnavailable(f"bad bus spec {text!r}: port must be a number 1..65535, e.g. udp:50000")
        port = int(port_text)
    return BusSpec("udp_multicast", group, (("port", port), ("hop_limit", 0)), text)


def parse_bus_spec(spec: str | None) -> BusSpec:
    """Parse a bus spec; raises :class:`BusUnavailable` (one line) for a spec it cannot understand.

    ``vcan0``/``can0``/``vcanN`` → socketcan; ``udp`` / ``udp:PORT`` / ``udp:GROUP:PORT`` → udp_multicast
    with hop_limit=0 (IPv4 group 239.74.163.2 by default); ``virtual[:CHANNEL]`` → python-can virtual;
    ``INTERFACE:CHANNEL`` → any python-can interface; ``""``/None → python-can's config.
    """
    text = (spec or "").strip()
    if not text:
        return BusSpec(None, None, (), "")
    if _SOCKETCAN_RE.match(text):
        return BusSpec("socketcan", text, (), text)
    head, _, rest = text.partition(":")
    if head in ("udp", "udp_multicast"):
        return _udp_spec(text, rest)
    if head == "virtual":
        return BusSpec("virtual", rest or VIRTUAL_DEFAULT_CHANNEL, (), text)
    if head in can.interfaces.VALID_INTERFACES:
        return BusSpec(head, rest or None, (), text)
    raise BusUnavailable(
        f"unknown bus {text!r}: use vcan0/can0 (SocketCAN), udp[:PORT] (host-local multicast, no kernel CAN "
        f"needed), virtual[:CHANNEL] (one process) or INTERFACE:CHANNEL with a python-can interface "
        f"({', '.join(sorted(can.interfaces.VALID_INTERFACES))})"
    )


def options_spec(spec: str, interface: str | None, channel: str | None) -> str:
    """The bus spec of ``--bus SPEC`` or of python-can's ``-i INTERFACE [-c CHANNEL]`` (one, not both)."""
    if interface is None:
        if channel is not None:
            raise BusUnavailable(f"-c {channel} needs -i INTERFACE (or give --bus INTERFACE:{channel})")
        return spec
    if spec:
        raise BusUnavailable(f"give the bus either as --bus {spec} or as -i {interface} [-c CHANNEL], not both")
    return f"{interface}:{channel}" if channel else interface


def parse_bus_kwargs(items: list[str]) -> dict[str, Any]:
    """``--bus-kwargs KEY=VALUE ...`` as python-can's tools read them (values cast by can.util.cast_from_string)."""
    out: dict[str, Any] = {}
    for item in items:
        match = _BUS_KWARG_RE.match(item)
        if match is None:
            raise BusUnavailable(
                f"bad --bus-kwargs item {item!r}: use KEY=VALUE, e.g. --bus-kwargs app_name=amt serial=1"
            )
        out[match["name"]] = can.util.cast_from_string(match["value"])
    return out


def _check_socketcan(channel: str) -> None:
    """Fail early, with the fix, when the kernel has no AF_CAN or the interface is missing or down."""
    virtual = channel.startswith(("vcan", "vxcan"))
    fix = _VCAN_FIX.format(ch=channel) if virtual else f"sudo ip link set {channel} up type can bitrate 1000000"
    if not hasattr(socket, "AF_CAN"):
        raise BusUnavailable(f"SocketCAN {channel}: this Python/OS has no AF_CAN (Linux only); use --bus udp")
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        raise BusUnavailable(
            f"SocketCAN {channel}: this kernel has no CAN support ({exc.strerror or exc}); load it with "
            f"`{fix}` (Ubuntu: install linux-modules-extra-$(uname -r) first), or use --bus udp "
            f"(host-local, needs no kernel CAN)"
        ) from None
    netdev = Path("/sys/class/net") / channel
    if not netdev.exists():
        raise BusUnavailable(f"SocketCAN interface {channel} does not exist: create it with `{fix}`, or use --bus udp")
    try:
        state = (netdev / "operstate").read_text().strip()
        flags = int((netdev / "flags").read_text().strip(), 16)
    except (OSError, ValueError):
        return
    if state == "down" or not flags & 0x1:  # IFF_UP
        raise BusUnavailable(f"SocketCAN interface {channel} is down: bring it up with `sudo ip link set up {channel}`")


def _udp_kwargs(spec: BusSpec, kwargs: dict[str, Any]) -> dict[str, Any]:
    merged = {**spec.kwargs, **kwargs}
    if merged.get("hop_limit", 0) != 0:
        raise BusUnavailable(
            f"udp_multicast with hop_limit={merged['hop_limit']} would send frames off this "
            f"host; the bench only allows hop_limit=0"
        )
    if merged.pop("receive_own_messages", False):
        raise BusUnavailable(
            "udp_multicast cannot be asked for receive_own_messages (python-can refuses it); "
            "on Linux a node gets its own frames back anyway: filter them with Codec.own()"
        )
    merged["hop_limit"] = 0
    merged.setdefault("port", UDP_DEFAULT_PORT)
    return merged


def _from_config(merged: dict[str, Any]) -> BusSpec:
    """The bus of python-can's configuration (can.ini, ~/.canrc, CAN_INTERFACE/CAN_CHANNEL), ``merged`` on top."""
    try:
        config = dict(can.util.load_config())
    except can.exceptions.CanInterfaceNotImplementedError as exc:
        if '"None"' in str(exc):
            raise BusUnavailable(
                "no bus given and no python-can configuration (can.ini, ~/.canrc, "
                "CAN_INTERFACE/CAN_CHANNEL): pass --bus vcan0, --bus udp or --bus virtual"
            ) from None
        raise BusUnavailable(
            f"python-can configuration names an unknown interface ({exc}); fix "
            f"CAN_INTERFACE or ~/.canrc, or pass --bus vcan0/udp/virtual"
        ) from None
    except Exception as exc:  # bad ports, unreadable config files
        raise BusUnavailable(
            f"no usable bus in the python-can configuration ({exc}); pass --bus vcan0, "
            f"--bus udp or --bus virtual, or set CAN_INTERFACE/CAN_CHANNEL"
        ) from None
    interface = config.pop("interface", None)
    channel = config.pop("channel", None)
    if interface is None:
        raise BusUnavailable(
            "no bus given and no python-can configuration (can.ini, ~/.canrc, "
            "CAN_INTERFACE/CAN_CHANNEL): pass --bus vcan0, --bus udp or --bus virtual"
        )
    merged = {**{k: v for k, v in config.items() if v is not None}, **merged}
    return BusSpec(interface, None if channel is None else str(channel), tuple(merged.items()), "")


def open_bus(spec: str | BusSpec | None, *, default_bitrate: int | None = None, **kwargs: Any) -> can.BusABC:
    """Open the bus ``spec`` names; extra ``kwargs`` go to the python-can constructor. ``default_bitrate``
    (the DBC's) is the adapter's bitrate unless ``kwargs`` or python-can's configuration give one, on every
    interface but :data:`NO_BITRATE`.

    Raises :class:`BusUnavailable` with a one-line reason and fix; never opens udp_multicast with a
    hop_limit other than 0.
    """
    bus_spec = spec if isinstance(spec, BusSpec) else parse_bus_spec(spec)
    interface, channel = bus_spec.interface, bus_spec.channel
    merged = {**bus_spec.kwargs, **kwargs}
    if interface is None:
        bus_spec = _from_config(merged)
        interface, channel, merged = bus_spec.interface, bus_spec.channel, bus_spec.kwargs
    if default_bitrate is not None and interface not in NO_BITRATE:
        merged.setdefault("bitrate", default_bitrate)
    where = bus_spec.describe()
    if "bitrate" in merged and "bitrate" not in bus_spec.kwargs:
        where += f" bitrate={merged['bitrate']}"
    if interface == "socketcan":
        if channel is None:
            raise BusUnavailable("SocketCAN needs an interface name: pass --bus vcan0 (or can0)")
        _check_socketcan(str(channel))
    elif interface == "udp_multicast":
        merged = _udp_kwargs(bus_spec, merged)
        channel = channel or UDP_GROUP_IPV4
        where = f"udp_multicast {channel} port={merged['port']} hop_limit=0"
    try:
        return can.Bus(interface=interface, channel=channel, **merged)
    except BusUnavailable:
        raise
    except Exception as exc:  # python-can backends raise many types (CanError, OSError, ImportError, ...)
        reason = " ".join(str(exc).split()) or type(exc).__name__
        hint = "or use --bus udp (host-local) / --bus virtual (one process)"
        if interface == "udp_multicast":
            hint = "check that this host has a multicast route (e.g. on lo), or use --bus virtual (one process)"
        raise BusUnavailable(f"cannot open bus {where}: {reason}; {hint}") from None


def free_udp_port() -> int:
    """A UDP port nobody on this host is bound to right now: one per test session or run."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("", 0))
        return int(sock.getsockname()[1])
