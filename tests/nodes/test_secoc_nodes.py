"""SecOC through the node runtime (docs/secoc.md): an intruder without the key that follows the real
ECU's counter is never obeyed and is reported; the node CLIs refuse a DBC enabling SecOC without a key in
one line; the key never reaches a file or the console."""

from __future__ import annotations

import json
import sys
import threading

import pytest

import ecu.cli
import plant_emulator.cli
from hilbus.bus.codec import Codec
from hilbus.bus.interface import open_bus
from hilbus.bus.secoc import KEY_ENV, fingerprint, new_key_hex
from hilbus.contract.messages import ACTUATION
from plant_emulator.node import e2e_summary
from tests.nodes.fakes import FakeEcu
from tests.nodes.nodetools import cli
from tests.nodes.pairs import in_background, run_realtime_pair
from tests.nodes.test_e2e_intrusion import SPOOF_A, RecordingPlant


@pytest.fixture(scope="module")
def keyless_spoof():
    """Realtime on the virtual bus, 0.8 s; from 0.2 s to 0.5 s an intruder that has the DBC but not the key
    answers each real ECU_Actuation frame it hears with one of 2 A, a valid CRC and the real ECU's next
    counter, under the plant's latest challenge (it hears those too)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # two realtime loops share one interpreter here
    channel = "virtual:secoc-spoof"
    pb, eb, ib = open_bus(channel), open_bus(channel), open_bus(channel)
    plant = RecordingPlant()
    intruder = Codec("ECU", key=bytes.fromhex(new_key_hex()))
    actuation = intruder.specs[ACTUATION].frame_id
    spoofs = []

    def inject(stop: threading.Event) -> None:
        while not stop.is_set() and plant.k < 500:
            msg = ib.recv(1e-3)
            if msg is None:
                continue
            if msg.arbitration_id != actuation:
                intruder.decode(msg)  # PLANT_ContractId: the intruder adopts the plant's challenge like the ECU
            elif plant.k >= 200:
                intruder._by_name[ACTUATION].tx_count = (msg.data[1] & 0x0F) + 1  # the real ECU's next counter
                ib.send(intruder.encode(ACTUATION, {"SolenoidCurrent": SPOOF_A, "EngineTorqueRequest": 0.0}))
                spoofs.append(plant.k)

    try:
        with in_background(inject):
            pr, er, pn, en = run_realtime_pair(plant, FakeEcu(), pb, eb, 800)
    finally:
        sys.setswitchinterval(old)
        for b in (pb, eb, ib):
            b.shutdown()
    return pr, pn, plant, len(spoofs)


def test_a_keyless_next_counter_spoof_is_never_obeyed(keyless_spoof):
    pr, pn, plant, spoofs = keyless_spoof
    assert spoofs >= 100  # one per real frame heard in the 0.3 s attack, fewer when its thread is late
    assert pr.exit_code == 0
    assert SPOOF_A not in plant.currents  # not once: the MAC fails whatever the counter
    assert plant.currents[-1] > 0.0  # the real ECU drives to the end


def test_a_keyless_spoof_is_counted_as_mac_and_reported(keyless_spoof):
    _, pn, _, spoofs = keyless_spoof
    summary = e2e_summary(pn.supervisor)["messages"][ACTUATION]
    # every spoof (and the ECU's first frames if it sent any before it heard the plant's first challenge)
    assert summary["mac"] >= spoofs and summary["replay"] == 0
    assert "E2E_INVALID" in [k for _, k, _ in pn.supervisor.events]


def test_a_dbc_enabling_secoc_without_a_key_is_one_line_and_exit_2(monkeypatch, capsys):
    monkeypatch.delenv(KEY_ENV)
    for main in (ecu.cli.main, plant_emulator.cli.main):
        assert main(["run", "--bus", "virtual:nokey", "--mode", "lockstep", "--timeout", "1"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--secoc-key" in err and KEY_ENV in err, err


def test_the_key_never_reaches_a_file_or_the_console(udp_bus, tmp_path):
    """The ECU alone with its key from --secoc-key: its log, runinfo and console carry the key's
    fingerprint at most (the key is loaded and checked: a bad one would be exit 2)."""
    key = new_key_hex()
    key_file = tmp_path / "key.txt"
    key_file.write_text(key + "\n")
    out = tmp_path / "out"
    out.mkdir()
    proc = cli(
        "ecu.cli",
        "run",
        "--bus",
        udp_bus,
        "--mode",
        "realtime",
        "--duration",
        "0.3",
        "--secoc-key",
        str(key_file),
        "--log",
        str(out / "ecu.log"),
    )
    info = json.loads((out / "runinfo-ecu.json").read_text())
    assert info["extra"]["secoc_key_fingerprint"] == fingerprint(bytes.fromhex(key))
    assert " 7E1#" in (out / "ecu.log").read_text()  # it ran: its contract id frames, while it waited for a plant
    texts = [proc.stdout, proc.stderr] + [p.read_text(errors="replace") for p in out.iterdir()]
    for text in texts:
        assert key not in text.lower() and key.upper() not in text
    raw = bytes.fromhex(key)
    assert all(raw not in p.read_bytes() for p in out.iterdir())


def test_hil_run_gives_both_nodes_one_key_through_their_environment(tmp_path, monkeypatch):
    """--secoc-key's file first, else $AMT_SECOC_KEY, else a new key per run; never on a command line."""
    import argparse

    from amt_hil.hil_run import _node_commands, _secoc_env

    key = new_key_hex()
    (tmp_path / "key").write_text(key)
    assert _secoc_env(argparse.Namespace(secoc_key=str(tmp_path / "key"))) == {KEY_ENV: key}
    monkeypatch.setenv(KEY_ENV, key.upper())
    assert _secoc_env(argparse.Namespace(secoc_key=None)) == {KEY_ENV: key.upper()}
    monkeypatch.delenv(KEY_ENV)
    first, second = (_secoc_env(argparse.Namespace(secoc_key=None))[KEY_ENV] for _ in range(2))
    assert len(bytes.fromhex(first)) == 16 and first != second  # a new one per run
    args = argparse.Namespace(
        mode="lockstep", rt_priority=None, mlock=False, transport=None, scenario="default", cpus="none",
        calibration=None, timeout=30.0, clutch="new", duration=None, overrides=[], sensors=None,
        secoc_key=str(tmp_path / "key"), mf4=False,
    )  # fmt: skip
    assert all(key not in " ".join(cmd) for cmd in _node_commands(args, tmp_path, "udp:1"))
