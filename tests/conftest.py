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


@pytest.fixture(scope="session")
def capsule_model() -> CompiledModel:
    """The trailer train with capsule collision bodies (radius 3 cm)."""
    return trailer_train(collision_radius=0.03).compile(memory_cache())
