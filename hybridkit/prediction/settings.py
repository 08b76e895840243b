"""How a candidate is predicted over the horizon of eq. (13):
[`PredictionSettings`][hybridkit.prediction.settings.PredictionSettings]."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hybridkit.compiled.integration import RK4_STABILITY_LIMIT
from hybridkit.errors import ParameterError
from hybridkit.parameters import PredictionPolicy, check_policy
from hybridkit.validation import positive_float

MAX_PREDICTION_STEPS = 100_000
"""Most fixed steps one prediction may take (``horizon / step``)."""


@dataclass(frozen=True)
class PredictionSettings:
    """How a candidate is predicted.

    Args:
        horizon: Length of the prediction, the paper's switching period ``Delta T`` [s].
        step: Integration step [s]; rounded down so that it divides the horizon.
        policy: How time-varying cost parameters are predicted (``"frozen"`` or
            ``"constant_velocity"``).

    Raises:
        ParameterError: for a non-positive horizon or step, a step longer than the
            horizon, or more than
            [`MAX_PREDICTION_STEPS`][hybridkit.prediction.settings.MAX_PREDICTION_STEPS]
            steps.
    """

    horizon: float
    step: float = 0.1
    policy: PredictionPolicy = "frozen"

    def __post_init__(self) -> None:
        positive_float("horizon", self.horizon)
        positive_float("step", self.step)
        check_policy(self.policy)
        if self.step > self.horizon:
            raise ParameterError(
                f"step = {self.step!r} s is longer than horizon = {self.horizon!r} s: the "
                "prediction would be one step of the whole horizon"
            )
        if self.horizon / self.step > MAX_PREDICTION_STEPS:
            raise ParameterError(
                f"horizon = {self.horizon!r} s in steps of {self.step!r} s takes "
                f"{self.horizon / self.step:.3g} steps; expected at most {MAX_PREDICTION_STEPS}"
            )

    @property
    def steps(self) -> int:
        """Number of integration steps over the horizon."""
        return max(1, math.ceil(self.horizon / self.step - 1e-9))


__all__ = ["MAX_PREDICTION_STEPS", "RK4_STABILITY_LIMIT", "PredictionSettings"]
