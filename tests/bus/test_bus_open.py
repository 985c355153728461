"""Bus specs, one-line BusUnavailable errors, and two nodes exchanging frames on virtual and udp buses."""

from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

import can
import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.interface import BusSpec, BusUnavailable, free_udp_port, open_bus, parse_bus_spec
from hilbus.bus.supervision import RxSupervisor
from hilbus.contract.mapping import (
    commands_to_signals,
    measurements_to_signals,
    signals_to_commands,
    signals_to_measurements,
)
from hilbus.contract.signals import Commands, Measurements, Synchro
from hilbus.runtime.endpoint import Endpoint
from tests.secoc_helpers import synced


@pytest.mark.parametrize(
    "spec,interface,channel,kwargs",
    [
        ("vcan0", "socketcan", "vcan0", {}),
        ("vcan12", "socketcan", "vcan12", {}),
        ("can0", "socketcan", "can0", {}),
        ("udp", "udp_multicast", "239.74.163.2", {"port": 43113, "hop_limit": 0}),
        ("udp:50123", "udp_multicast", "239.74.163.2", {"port": 50123, "hop_limit": 0}),
        ("udp:239.1.2.3:4000", "udp_multicast", "239.1.2.3", {"port": 4000, "hop_limit": 0}),
        ("udp:[ff11::1]:4001", "udp_multicast", "ff11::1", {"port": 4001, "hop_limit": 0}),
        ("virtual", "virtual", "amt-hil", {}),
        ("virtual:bench", "virtual", "bench", {}),
        ("pcan:PCAN_USBBUS1", "pcan", "PCAN_USBBUS1", {}),
        ("socketcan:vcan1", "socketcan", "vcan1", {}),
        ("udp_multicast:239.74.163.2", "udp_multicast", "239.74.163.2", {"port": 43113, "hop_limit": 0}),
        ("", None, None, {}),
    ],
)
def test_parse_bus_spec(spec, interface, channel, kwargs):
    parsed = parse_bus_spec(spec)
    assert (parsed.interface, parsed.channel, parsed.kwargs) == (interface, channel, kwargs)
    assert parse_bus_spec(None if spec == "" else spec) == parsed


@pytest.mark.parametrize(
    "spec", ["foo", "vcan", "udp:abc", "udp:0", "udp:70000", "udp:10.0.0.1:5000", "udp:[ff11::1", "nosuchiface:chan"]
)
def test_bad_specs_give_one_line(spec):
    with pytest.raises(BusUnavailable) as info:
        parse_bus_spec(spec)
    assert "\n" not in str(info.value) and spec.split(":")[0] in str(info.value)


def test_udp_always_host_local(udp_port):
    assert parse_bus_spec(f"udp:{udp_port}").kwargs == {"port": udp_port, "hop_limit": 0}
    for bad in ({"hop_limit": 1}, {"hop_limit": 255}):
        with pytest.raises(BusUnavailable, match="hop_limit"):
            open_bus(f"udp:{udp_port}", **bad)
    with pytest.raises(BusUnavailable, match="hop_limit"):
        open_bus(BusSpec("udp_multicast", "239.74.163.2", (("port", udp_port), ("hop_limit", 1))))
    with pytest.raises(BusUnavailable, match="own"):
        open_bus(f"udp:{udp_port}", receive_own_messages=True)
    bus = open_bus(f"udp:{udp_port}")
    try:
        sock = bus._multicast._socket
        assert sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
    finally:
        bus.shutdown()


def test_udp_from_python_can_config_is_forced_host_local(monkeypatch, tmp_path, udp_port):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    monkeypatch.setenv("CAN_CHANNEL", "239.74.163.2")
    monkeypatch.setenv("CAN_CONFIG", f'{{"port": {udp_port}}}')
    bus = open_bus("")
    try:
        assert bus._multicast._socket.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
    finally:
        bus.shutdown()
    monkeypatch.setenv("CAN_CONFIG", f'{{"port": {udp_port}, "hop_limit": 1}}')
    with pytest.raises(BusUnavailable, match="hop_limit"):
        open_bus(None)


def test_python_can_config_virtual_and_missing(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("CAN_CONFIG", raising=False)
    monkeypatch.delenv("CAN_CHANNEL", raising=False)
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    if not Path("/etc/can.conf").exists():
        with pytest.raises(BusUnavailable) as info:
            open_bus("")
        assert "--bus" in str(info.value) and "\n" not in str(info.value)
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "cfgtest")
    bus = open_bus(None)
    try:
        assert isinstance(bus, can.interfaces.virtual.VirtualBus) and bus.channel_info.endswith("cfgtest")
    finally:
        bus.shutdown()


def test_socketcan_unavailable_says_how_to_fix():
    """This kernel has no AF_CAN: the error names the vcan commands and the udp alternative, in one line."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        have_can = True
    except (OSError, AttributeError):
        have_can = False
    if have_can:
        pytest.skip("this kernel has SocketCAN; the no-AF_CAN message cannot be produced here")
    with pytest.raises(BusUnavailable) as info:
        open_bus("vcan0")
    text = str(info.value)
    assert "\n" not in text
    assert "ip link add dev vcan0 type vcan" in text and "modprobe vcan" in text and "--bus udp" in text


def test_free_udp_port_is_bindable():
    ports = {free_udp_port() for _ in range(5)}
    assert all(1024 <= p <= 65535 for p in ports) and len(ports) >= 2
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", ports.pop()))


M = Measurements(
    omega_e=210.0,
    omega_c=180.0,
    omega_w=40.0,
    x_c=0.0101,
    p_a=12e5,
    engine_torque=80.0,
    gear=2,
    synchro=Synchro.IN_GEAR,
    pedal=0.3,
    shift_request=1,
)
C = Commands(solenoid_current=0.8, engine_torque_request=95.0, synchro_torque=0.0, gear_request=2)


def _drain(bus: can.BusABC, codec: Codec, sup: RxSupervisor, want: int, timeout: float = 2.0) -> int:
    """Receive until ``want`` frames from the peer were taken; return how many own echoes were skipped."""
    echoes = taken = 0
    end = time.monotonic() + timeout
    while taken < want and time.monotonic() < end:
        msg = bus.recv(0.05)
        if msg is None:
            continue
        if codec.own(msg):
            echoes += 1
            continue
        if sup.on_frame(codec.decode(msg), time.monotonic()) is not None:
            taken += 1
    assert taken == want, f"got {taken} of {want} frames"
    return echoes


def _exchange(spec: str, cycles: int = 20) -> tuple[int, int]:
    plant_bus, ecu_bus = open_bus(spec), open_bus(spec)
    plant, ecu = Codec("PLANT"), Codec("ECU")
    synced(plant, ecu)
    now = time.monotonic()
    ecu_sup, plant_sup = RxSupervisor(ecu, now), RxSupervisor(plant, now)
    echoes = [0, 0]
    try:
        for _ in range(cycles):
            sigs = measurements_to_signals(M)
            for name, values in sigs.items():
                plant_bus.send(plant.encode(name, values))
            echoes[1] += _drain(ecu_bus, ecu, ecu_sup, len(sigs))
            cmds = commands_to_signals(C)
            for name, values in cmds.items():
                ecu_bus.send(ecu.encode(name, values))
            echoes[0] += _drain(plant_bus, plant, plant_sup, len(cmds))
        assert signals_to_measurements(ecu_sup.latest) == signals_to_measurements(
            {n: plant.quantize(n, v) for n, v in measurements_to_signals(M).items()}
        )
        assert signals_to_commands(plant_sup.latest).engine_torque_request == pytest.approx(95.0)
        for sup in (ecu_sup, plant_sup):
            assert sup.total_rejected() == 0
            for name in ("PLANT_Speeds", "ECU_Actuation"):
                if name in sup.counts:
                    assert sup.counts[name].received == cycles and sup.counts[name].lost == 0
        return echoes[0], echoes[1]
    finally:
        plant_bus.shutdown()
        ecu_bus.shutdown()


def test_two_nodes_on_virtual():
    assert _exchange("virtual:exchange-test") == (0, 0)  # python-can's virtual bus does not echo


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="multicast loopback to the sender is Linux behaviour")
def test_two_nodes_on_udp_ignore_their_own_echo(udp_port):
    plant_echoes, ecu_echoes = _exchange(f"udp:{udp_port}")
    # Linux loops multicast back to the sending socket: each node received its own frames and skipped them
    # (the exchange asserts no rejection and exact counts, so none was mistaken for the peer's).
    assert plant_echoes >= 5 and ecu_echoes >= 3


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="multicast loopback to the sender is Linux behaviour")
def test_lockstep_polling_reads_the_udp_socket_directly_and_gives_the_same_frames(udp_port):
    """The endpoint's polling fast path (python-can's udp socket read directly) is taken on udp_multicast,
    returns the same frames as python-can's own recv would, and drops own echoes before building them."""
    spec = f"udp:{udp_port}"
    plant_bus, ecu_bus = open_bus(spec), open_bus(spec)
    plant, ecu = Endpoint(plant_bus, Codec("PLANT")), Endpoint(ecu_bus, Codec("ECU"))
    try:
        assert ecu._udp_socket is not None, "python-can's udp_multicast internals moved: the fast path is off"
        ecu.spin_s = 0.05
        sent = [plant.send(name, values) for name, values in measurements_to_signals(M).items()]
        ecu.send("ECU_Actuation", commands_to_signals(C)["ECU_Actuation"])  # its own echo comes back last
        got = [ecu.recv(1.0) for _ in sent]
        assert [(m.arbitration_id, bytes(m.data), m.dlc) for m in got] == [
            (m.arbitration_id, bytes(m.data), m.dlc) for m in sent
        ]
        assert ecu.recv(0.05) is None and ecu.counts.echoes == 1
    finally:
        plant_bus.shutdown()
        ecu_bus.shutdown()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="multicast loopback to the sender is Linux behaviour")
def test_own_echoes_are_known_by_their_datagram_and_an_intruder_on_an_own_id_is_not(udp_port):
    """The frames a node sends go out as python-can's datagrams (another python-can node reads them), their
    echoes are dropped by their bytes, and a frame on the node's own id that it did not send is foreign."""
    spec = f"udp:{udp_port}"
    plant_bus, intruder_bus, listener = open_bus(spec), open_bus(spec), open_bus(spec)
    plant = Endpoint(plant_bus, Codec("PLANT"))
    try:
        plant.spin_s = 0.05
        sent = [plant.send(name, values) for name, values in measurements_to_signals(M).items()]
        heard = [listener.recv(1.0) for _ in sent]  # python-can's own recv reads what the fast path wrote
        assert [(m.arbitration_id, bytes(m.data)) for m in heard] == [(m.arbitration_id, bytes(m.data)) for m in sent]
        intruder_bus.send(Codec("PLANT").encode("PLANT_Speeds", {"EngineSpeed": 7000.0}))
        assert plant.recv(0.2) is None
        assert plant.counts.echoes == len(sent) and plant.counts.foreign == {"PLANT_Speeds": 1}
    finally:
        for bus in (plant_bus, intruder_bus, listener):
            bus.shutdown()
