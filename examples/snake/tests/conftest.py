from __future__ import annotations

import pytest
from hybridkit_snake import SnakeRobot

from hybridkit import CompilationCache


@pytest.fixture(scope="session")
def snake6() -> SnakeRobot:
    return SnakeRobot(6, cache=CompilationCache(None))
