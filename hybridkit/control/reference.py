"""Desired trajectories $w_d(t)$ of the controlled coordinates (eqs. (5), (7))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from hybridkit.validation import FloatArray, as_vector


@runtime_checkable
class Reference(Protocol):
    """A desired trajectory and its time derivative."""

    def value(self, t: float) -> FloatArray:
        """``w_d(t)``."""
        ...

    def rate(self, t: float) -> FloatArray:
        """``dw_d/dt (t)``."""
        ...


@dataclass(frozen=True, init=False)
class LinearReference:
    """``w_d(t) = start + rate * t`` (the paper's section 4 uses ``[0.005 t, 0, pi]``)."""

    start: FloatArray
    velocity: FloatArray

    def __init__(self, start: ArrayLike, velocity: ArrayLike) -> None:
        start_vector = as_vector("start", start)
        object.__setattr__(self, "start", start_vector)
        object.__setattr__(self, "velocity", as_vector("velocity", velocity, start_vector.size))

    def value(self, t: float) -> FloatArray:
        """``start + velocity * t``."""
        result: FloatArray = self.start + self.velocity * t
        return result

    def rate(self, t: float) -> FloatArray:
        """``velocity``."""
        return self.velocity

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, LinearReference)
            and np.array_equal(self.start, other.start)
            and np.array_equal(self.velocity, other.velocity)
        )

    def __hash__(self) -> int:
        return hash((self.start.tobytes(), self.velocity.tobytes()))
