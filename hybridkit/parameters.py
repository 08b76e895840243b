"""Time-varying parameters of a cost (an obstacle's position) and how they are predicted.

The controller reads a source at the current time; the mode search (eq. (13)) must
predict it over the horizon from what is known at $t_k$. The paper freezes the obstacle
at $(x_{ob}(t_k), y_{ob}(t_k))$ (``"frozen"``); ``"constant_velocity"`` extrapolates
from the position and velocity at $t_k$.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from hybridkit.errors import ParameterError
from hybridkit.validation import FloatArray, as_vector

PredictionPolicy = Literal["frozen", "constant_velocity"]
PREDICTION_POLICIES: tuple[PredictionPolicy, ...] = ("frozen", "constant_velocity")


@runtime_checkable
class ParameterSource(Protocol):
    """A vector of parameters that may change with time."""

    def at(self, t: float) -> FloatArray:
        """The parameters at time ``t``."""
        ...

    def rate(self, t: float) -> FloatArray:
        """Their time derivative at ``t``."""
        ...


def check_policy(policy: str) -> PredictionPolicy:
    """``policy`` if it names a prediction policy, else a
    [`ParameterError`][hybridkit.errors.ParameterError]."""
    for known in PREDICTION_POLICIES:
        if policy == known:
            return known
    raise ParameterError(
        f"prediction policy {policy!r} is unknown; expected one of {PREDICTION_POLICIES}"
    )


@dataclass(frozen=True, eq=False, init=False)
class LinearMotion:
    """``p(t) = start + velocity * (t - t0)``: a constant-velocity parameter vector."""

    start: FloatArray
    velocity: FloatArray
    t0: float

    def __init__(self, start: ArrayLike, velocity: ArrayLike, t0: float = 0.0) -> None:
        start_vector = as_vector("start", start)
        object.__setattr__(self, "start", start_vector)
        object.__setattr__(self, "velocity", as_vector("velocity", velocity, start_vector.size))
        object.__setattr__(self, "t0", float(t0))

    def at(self, t: float) -> FloatArray:
        """``start + velocity * (t - t0)``."""
        result: FloatArray = self.start + self.velocity * (t - self.t0)
        return result

    def rate(self, t: float) -> FloatArray:
        """``velocity``."""
        return self.velocity


def predicted_source(
    source: ParameterSource, t_now: float, policy: PredictionPolicy
) -> LinearMotion:
    """The prediction of ``source`` over a horizon starting at ``t_now``.

    ``"frozen"``: held at its value at ``t_now``; ``"constant_velocity"``: moved on from
    there at its rate at ``t_now``.
    """
    start = source.at(t_now)
    if policy == "frozen":
        return LinearMotion(start, np.zeros_like(start), t_now)
    return LinearMotion(start, source.rate(t_now), t_now)
