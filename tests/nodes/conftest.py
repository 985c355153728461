"""Fixtures for the node tests (helpers live in nodetools.py, fakes.py, pairs.py, reference.py)."""

from __future__ import annotations

import pytest


@pytest.fixture
def udp_bus() -> str:
    """A host-local udp bus spec on a port nobody uses right now."""
    from hilbus.bus.interface import free_udp_port

    return f"udp:{free_udp_port()}"
