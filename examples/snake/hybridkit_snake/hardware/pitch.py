r"""Lifting wheels with the pitch joints: Table 1 and the PI law of eq. (14).

Table 1 sets the desired pitch angle $\psi_{id}$ of wheeled link $i$ from whether it and
its neighbours $i-1$, $i+1$ are grounded: a grounded link gets $+\alpha$ for each lifted
neighbour, a lifted link $-\alpha$ for each grounded neighbour (so $2\alpha, \alpha,
\alpha, 0$ and $0, -\alpha, -\alpha, -2\alpha$).

**Head and tail.** Only wheeled links (2..n) have pitch servos. The head link 1 has no
wheel to lift and no pitch joint, and there is no link $n+1$: a missing or wheelless
neighbour adds nothing. So link 2's target depends on link 3 alone and link $n$'s on
link $n-1$ alone.

Eq. (14) drives each pitch joint to its target:

$$
\dot\psi_i = -K_P(\psi_i - \psi_{id}) - K_I \int (\psi_i - \psi_{id})\,dt
$$

[`grounded_from_pitch`][hybridkit_snake.hardware.pitch.grounded_from_pitch] inverts
Table 1 (the emulated robot's ground contact): positive targets mean grounded, negative
lifted, and a zero takes the state of a neighbour it agrees with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hybridkit import FloatArray, positive_float
from hybridkit.errors import DimensionError, ParameterError


def pitch_targets(grounded: Sequence[bool], alpha: float) -> FloatArray:
    r"""Table 1: $\psi_{id}$ of links 2..n from their grounded flags [rad].

    Args:
        grounded: One flag per wheeled link 2..n, in order.
        alpha: The paper's $\alpha$ (``pi/120`` in section 5) [rad].
    """
    positive_float("alpha", alpha)
    flags = [bool(g) for g in grounded]
    targets = np.zeros(len(flags))
    for i, on_ground in enumerate(flags):
        neighbours = [flags[j] for j in (i - 1, i + 1) if 0 <= j < len(flags)]
        if on_ground:
            targets[i] = alpha * sum(not g for g in neighbours)
        else:
            targets[i] = -alpha * sum(neighbours)
    return targets


def grounded_from_pitch(
    psi: Sequence[float], alpha: float, previous: Sequence[bool] | None = None
) -> tuple[bool, ...]:
    """Which wheeled links are grounded, from pitch angles near Table 1's targets.

    An angle above ``alpha / 2`` means grounded, below ``-alpha / 2`` lifted; an angle
    near zero takes the state of a decided neighbour (by Table 1 a zero is a grounded
    link among grounded ones, or a lifted one among lifted ones). Links left undecided keep their
    ``previous`` state (all grounded if none).
    """
    angles = np.asarray(psi, dtype=float)
    state: list[bool | None] = [
        True if a > alpha / 2 else False if a < -alpha / 2 else None for a in angles
    ]
    changed = True
    while changed:
        changed = False
        for i, value in enumerate(state):
            if value is not None:
                continue
            for j in (i - 1, i + 1):
                if 0 <= j < len(state) and state[j] is not None:
                    # a lifted link next to a grounded one would read -alpha or less, and
                    # a grounded one next to a lifted one +alpha or more: a zero agrees
                    state[i] = state[j]
                    changed = True
                    break
    fallback = list(previous) if previous is not None else [True] * len(state)
    return tuple(fallback[i] if s is None else s for i, s in enumerate(state))


@dataclass
class PitchController:
    """Eq. (14) for every pitch joint, integrated at the control period.

    Args:
        K_P: Proportional gain [1/s] (4 in section 5).
        K_I: Integral gain [1/s^2] (0.1 in section 5).
        count: Number of pitch joints.
    """

    K_P: float
    K_I: float
    count: int
    integral: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        positive_float("K_P", self.K_P)
        positive_float("K_I", self.K_I)
        if self.count < 1:
            raise ParameterError(f"count must be >= 1, got {self.count}")
        self.integral = np.zeros(self.count)

    def rate(self, psi: FloatArray, targets: FloatArray, dt: float) -> FloatArray:
        r"""$\dot\psi$ of eq. (14), accumulating the integral over ``dt`` [s]."""
        psi, targets = np.asarray(psi, float), np.asarray(targets, float)
        if psi.shape != (self.count,) or targets.shape != (self.count,):
            bad = psi.shape if psi.shape != (self.count,) else targets.shape
            raise DimensionError("psi and targets", f"({self.count},)", bad)
        error = psi - targets
        self.integral = self.integral + error * dt
        result: FloatArray = -self.K_P * error - self.K_I * self.integral
        return result
