"""What a prediction of eq. (13) found for one candidate:
[`Prediction`][hybridkit.prediction.outcome.Prediction], and the names of the reasons a
candidate leaves a batch."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from hybridkit.errors import PredictionDivergedWarning
from hybridkit.guards.base import GuardViolation
from hybridkit.modes.space import Mode
from hybridkit.prediction.settings import RK4_STABILITY_LIMIT
from hybridkit.validation import FloatArray, user_stacklevel

SINGULAR = "singular configuration"
DIVERGED = "prediction diverged"
NON_FINITE_COST = "non-finite cost V"


@dataclass(frozen=True)
class Prediction:
    """The prediction of one candidate mode.

    Attributes:
        mode: The candidate.
        integral: The trapezoidal integral of ``V`` over the samples reached.
        violation: Why the candidate left the batch (a flow guard, a singular
            configuration, divergence), or None.
        completed: Whether the whole horizon was predicted.
        times: Sample times reached, ``(J,)`` (empty unless trajectories were kept).
        q: Predicted configurations, ``(J, n_q)`` (likewise).
        costs: ``V`` at each sample that got one (likewise).
        end_q: The predicted configuration at the horizon's end, ``(n_q,)``, where the
            whole horizon was predicted (empty otherwise): where a chained prediction of
            the next interval starts (both paths, with or without trajectories).
    """

    mode: Mode
    integral: float
    violation: GuardViolation | None
    completed: bool
    times: FloatArray
    q: FloatArray
    costs: FloatArray
    end_q: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def feasible(self) -> bool:
        """Completed with no violation."""
        return self.completed and self.violation is None

    @property
    def bounded(self) -> bool:
        """Cut short by the bound: neither completed nor rejected."""
        return not self.completed and self.violation is None


def warn_diverged(mode: Mode, t0: float, step: int, t: float, stiffness: float, h: float) -> None:
    """Say that ``mode``'s prediction diverged at ``step``, so it is not ranked (both the
    numpy and the compiled path; the warning points at the user's call, outside hybridkit)."""
    warnings.warn(
        f"the prediction of {mode} from t = {t0:.6g} s diverged at step {step} "
        f"(t = {t:.6g} s): RK4 stiffness estimate |h lambda| = {stiffness:.3g} > "
        f"{RK4_STABILITY_LIMIT}; it is not ranked (shorten the prediction step "
        f"h = {h:.3g} s, or lower the gains)",
        PredictionDivergedWarning,
        stacklevel=user_stacklevel(),
    )
