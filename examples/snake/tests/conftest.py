from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hybridkit_snake import SnakeRobot

from hybridkit import CompilationCache

# the core's test helpers (loading exported C and Python models) serve these tests too
sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tests"))


@pytest.fixture
def patient_bus(monkeypatch):
    """dynamixel-sdk waiting up to 0.5 s for a status packet, not 34 ms (twice its 16 ms
    USB latency timer, plus 2 ms): an emulator that is a thread of the test process is
    held back that long on a loaded machine, and the SDK counts a late reply as lost.
    For tests of what the loop does with the servos' answers, not of their timing."""
    import dynamixel_sdk

    monkeypatch.setattr(dynamixel_sdk.port_handler, "LATENCY_TIMER", 250)


@pytest.fixture(scope="session")
def snake6() -> SnakeRobot:
    return SnakeRobot(6, cache=CompilationCache(None))
