"""Shared fixtures for the simulator and sensor tests: small tracks that follow the
TRACK CONTRACT (see sbamp_twin/sim/world.py), so these tests never wait for models/tracks."""

from __future__ import annotations

from pathlib import Path

import pytest

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
CORRIDOR = FIXTURES / "corridor_5x2.xml"  # free space x in [0, 5], y in [-1, 1]
STRAIGHT = FIXTURES / "straight_40m.xml"  # free space x in [-5, 35], y in [-4, 4]
OPEN_FLOOR = FIXTURES / "open_floor.xml"  # open floor, one box at x = 28 m


@pytest.fixture
def corridor_xml() -> Path:
    return CORRIDOR


@pytest.fixture
def straight_xml() -> Path:
    return STRAIGHT


@pytest.fixture
def open_floor_xml() -> Path:
    return OPEN_FLOOR
