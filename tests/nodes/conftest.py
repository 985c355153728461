"""Fixtures for the node tests (helpers live in nodetools.py, fakes.py, pairs.py, reference.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def udp_bus() -> str:
    """A host-local udp bus spec on a port nobody uses right now."""
    from hilbus.bus.interface import free_udp_port

    return f"udp:{free_udp_port()}"
