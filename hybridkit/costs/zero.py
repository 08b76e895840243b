"""``V = 0``: no sub-task, so the null-space term of eq. (5) vanishes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.costs.base import Cost
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class ZeroCost(Cost):
    """``V = 0``."""

    def compiled_terms(self) -> tuple[CompiledTerm, ...]:
        """Nothing to add: no terms."""
        return ()

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``(0, 0)``."""
        return 0.0, np.zeros(kinematics.q.size)

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """Zeros."""
        return np.zeros(batch.q.shape[0]), np.zeros(batch.q.shape)
