from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from models import memory_cache, trailer_train

from hybridkit import CompiledModel


@pytest.fixture(scope="session")
def train_model() -> CompiledModel:
    return trailer_train().compile(memory_cache())
