"""Fixtures for the bus tests: the two nodes' codecs and one udp port per test session."""

from __future__ import annotations

import pytest

from hilbus.bus.codec import Codec
from hilbus.bus.interface import free_udp_port


@pytest.fixture(scope="session")
def udp_port() -> int:
    """A port of its own for this session, so parallel sessions on the host never cross-talk."""
    return free_udp_port()


@pytest.fixture()
def plant() -> Codec:
    return Codec("PLANT")


@pytest.fixture()
def ecu() -> Codec:
    return Codec("ECU")


def peer_of(node: str) -> str:
    return "ECU" if node == "PLANT" else "PLANT"
