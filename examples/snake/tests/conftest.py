from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hybridkit_snake import SnakeRobot

from hybridkit import CompilationCache

# the core's test helpers (loading exported C and Python models) serve these tests too
sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tests"))


@pytest.fixture(scope="session")
def snake6() -> SnakeRobot:
    return SnakeRobot(6, cache=CompilationCache(None))
