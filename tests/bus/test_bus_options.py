"""python-can's standard bus options beside ``--bus SPEC`` (``-i``, ``-c``, ``-b``, ``--bus-kwargs``, as
``can.cli.add_bus_arguments`` names them), the DBC's bitrate passed when a real adapter is opened, and
``doctor``'s list of the adapters python-can detects, bounded in time.

The DBC declares ``BA_ "Baudrate" 1000000`` (dbc/amt.dbc, read here from the file's text); python-can's
``virtual`` interface stands in for an adapter where a bus is really opened, a recording stand-in for
``can.Bus`` where only the constructor's arguments matter (no PCAN driver here)."""

from __future__ import annotations

import re
import threading

import can
import pytest

from ecu import cli as ecu_cli
from hilbus.bus import interface
from hilbus.bus.codec import DEFAULT_DBC, Codec
from hilbus.bus.interface import BusUnavailable, options_spec, parse_bus_kwargs
from hilbus.cli import common, doctor

DBC_BITRATE = int(re.search(r'BA_ "Baudrate" (\d+);', DEFAULT_DBC.read_text()).group(1))


@pytest.fixture
def constructed(monkeypatch):
    """The keyword arguments each can.Bus(...) call of hilbus.bus.interface got (no bus is opened)."""
    calls: list[dict] = []
    monkeypatch.setattr(interface.can, "Bus", lambda **kw: calls.append(kw) or object())
    return calls


def _run_args(*argv: str):
    return ecu_cli._parser().parse_args(["run", *argv])


def test_the_dbc_declares_one_megabit():
    assert DBC_BITRATE == 1_000_000 and Codec("ECU").bitrate == DBC_BITRATE


def test_a_real_adapter_is_opened_at_the_dbcs_bitrate(constructed):
    args = _run_args("-i", "pcan", "-c", "PCAN_USBBUS1")
    common.open_bus(args, Codec("ECU"))
    assert constructed == [{"interface": "pcan", "channel": "PCAN_USBBUS1", "bitrate": DBC_BITRATE}]
    assert args.bus == "pcan:PCAN_USBBUS1"  # what the run info and the peer hints name


def test_the_spec_form_gets_the_bitrate_too_and_b_overrides_it(constructed):
    common.open_bus(_run_args("--bus", "kvaser:0"), Codec("ECU"))
    common.open_bus(_run_args("--bus", "kvaser:0", "-b", "500000"), Codec("ECU"))
    assert [c["bitrate"] for c in constructed] == [DBC_BITRATE, 500_000]


def test_bus_kwargs_reach_the_constructor_cast_as_python_can_casts_them(constructed):
    args = _run_args("-i", "vector", "-c", "1", "--bus-kwargs", "app_name=amt", "serial=1234", "fd=False")
    common.open_bus(args, Codec("ECU"))
    assert constructed[0] == {
        "interface": "vector", "channel": "1", "app_name": "amt", "serial": 1234, "fd": False, "bitrate": DBC_BITRATE,
    }  # fmt: skip


def test_host_local_buses_get_no_bitrate(constructed):
    for spec in ("virtual:x", "udp:50123"):
        common.open_bus(_run_args("--bus", spec), Codec("ECU"))
    assert all("bitrate" not in c for c in constructed)


def test_i_and_c_open_a_real_virtual_bus():
    args = _run_args("-i", "virtual", "-c", "bus-options", "--bus-kwargs", "receive_own_messages=True")
    bus = common.open_bus(args, Codec("ECU"))
    try:
        assert isinstance(bus, can.interfaces.virtual.VirtualBus) and bus.channel_info.endswith("bus-options")
        bus.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
        echo = bus.recv(timeout=1.0)
        assert echo is not None and echo.arbitration_id == 0x123  # receive_own_messages=True arrived as a bool
    finally:
        bus.shutdown()


@pytest.mark.parametrize(
    ("spec", "iface", "channel", "want"),
    [
        ("udp:5000", None, None, "udp:5000"),
        ("", "pcan", "PCAN_USBBUS1", "pcan:PCAN_USBBUS1"),
        ("", "pcan", None, "pcan"),
    ],
)
def test_options_spec(spec, iface, channel, want):
    assert options_spec(spec, iface, channel) == want


@pytest.mark.parametrize(("spec", "iface", "channel"), [("udp", "pcan", None), ("", None, "PCAN_USBBUS1")])
def test_options_spec_refuses_two_buses_or_a_channel_alone(spec, iface, channel):
    with pytest.raises(BusUnavailable):
        options_spec(spec, iface, channel)


def test_parse_bus_kwargs_refuses_what_is_no_key_value():
    assert parse_bus_kwargs(["x=0.5", "name=a"]) == {"x": 0.5, "name": "a"}
    with pytest.raises(BusUnavailable, match="KEY=VALUE"):
        parse_bus_kwargs(["serial"])


@pytest.mark.parametrize(
    "argv",
    [["--bus", "udp", "-i", "virtual"], ["-c", "PCAN_USBBUS1"], ["--bus", "virtual", "--bus-kwargs", "=1"]],
)
def test_conflicting_bus_options_are_one_line_and_exit_2(argv, capsys):
    assert ecu_cli.main(["run", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ecu: ") and "\n" not in err


@pytest.mark.parametrize("rate", ["fast", "0", "-5"])
def test_a_bad_bitrate_is_a_usage_error(rate, capsys):
    with pytest.raises(SystemExit) as exc:
        ecu_cli.main(["run", "-b", rate])
    assert exc.value.code == 2 and "bitrate" in capsys.readouterr().err


def test_doctor_lists_detected_adapters_as_options(monkeypatch):
    configs = [
        {"interface": "pcan", "channel": "PCAN_USBBUS1"},
        {"interface": "virtual", "channel": "x"},  # host-local: no adapter
        {"interface": "kvaser", "channel": 0},
    ]
    monkeypatch.setattr(doctor.can, "detect_available_configs", lambda: configs)
    probe = doctor.probe_adapters(timeout_s=5.0)
    assert probe.ok and probe.detail == "-i pcan -c PCAN_USBBUS1; -i kvaser -c 0"


def test_doctor_gives_up_on_a_slow_detection(monkeypatch):
    release = threading.Event()
    monkeypatch.setattr(doctor.can, "detect_available_configs", lambda: release.wait(10) and [])
    try:
        probe = doctor.probe_adapters(timeout_s=0.2)
    finally:
        release.set()
    assert not probe.ok and "did not finish within 0.2 s" in probe.detail
