"""Fixtures for the node tests (helpers live in nodetools.py, fakes.py, pairs.py, reference.py)."""

from __future__ import annotations

import sys

import pytest


@pytest.fixture
def udp_bus() -> str:
    """A host-local udp bus spec on a port nobody uses right now."""
    from hilbus.bus.interface import free_udp_port

    return f"udp:{free_udp_port()}"


@pytest.fixture
def quick_thread_switches():
    """Several realtime loops share one interpreter in these tests: switch threads every 0.2 ms."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)
    yield
    sys.setswitchinterval(old)
