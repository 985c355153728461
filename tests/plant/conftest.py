"""Fixtures for the plant tests."""

import pytest

from plant_emulator import load_params


@pytest.fixture(scope="session")
def params():
    return load_params()
