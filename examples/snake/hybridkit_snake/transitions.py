r"""How long the snake's pitch joints take to put a wheel down or lift it (section 5).

A wheel changes contact through its pitch joint and its neighbours' (Table 1), each
driven to its new target by eq. (14),

$$
\dot\psi = -K_P(\psi - \psi_d) - K_I \int (\psi - \psi_d)\,dt .
$$

After a step of the target the error $e = \psi - \psi_d$ obeys $\ddot z + K_P \dot z +
K_I z = 0$ for $z = \int e\,dt$, $z(0) = 0$, $\dot z(0) = e_0$, so

$$
\frac{e(t)}{e_0} = \frac{r_1 e^{r_1 t} - r_2 e^{r_2 t}}{r_1 - r_2},
\qquad r_{1,2} = \frac{-K_P \pm \sqrt{K_P^2 - 4K_I}}{2},
$$

the same for every joint and every step size. A wheel is taken to be down (or up) once
its joint has settled within ``settle`` of its new target, by default 2 %: 0.918 s with
section 5's $K_P = 4$, $K_I = 0.1$, the "about 1 s" the paper measured from the start of
a switch to the pitch angle reaching its target. Lifting and putting down take equally
long, so a switch changes every contact at one instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from hybridkit import FloatArray, TransitionModel, positive_float
from hybridkit.errors import ParameterError


def pitch_error_ratio(t: ArrayLike, K_P: float, K_I: float) -> FloatArray:
    """``e(t) / e_0`` of eq. (14) after a step of the target (see the module doc)."""
    times = np.asarray(t, dtype=float)
    discriminant = K_P * K_P - 4.0 * K_I
    if discriminant > 0.0:
        root = math.sqrt(discriminant)
        r1, r2 = (-K_P + root) / 2.0, (-K_P - root) / 2.0
        result: FloatArray = (r1 * np.exp(r1 * times) - r2 * np.exp(r2 * times)) / (r1 - r2)
        return result
    if discriminant == 0.0:
        r = -K_P / 2.0
        critical: FloatArray = np.exp(r * times) * (1.0 + r * times)
        return critical
    sigma, omega = -K_P / 2.0, math.sqrt(-discriminant) / 2.0
    ringing: FloatArray = np.exp(sigma * times) * (
        np.cos(omega * times) + sigma / omega * np.sin(omega * times)
    )
    return ringing


def pitch_settle_time(K_P: float, K_I: float, settle: float = 0.02) -> float:
    """Seconds until ``|e| <= settle |e_0|`` for good under eq. (14) [s].

    The last exit from the band is found on a 1 ms grid up to where the slower mode has
    decayed by ``e^-20``, then refined by Brent's method.

    Raises:
        ParameterError: for non-positive gains or ``settle`` outside ``(0, 1)``.
    """
    positive_float("K_P", K_P)
    positive_float("K_I", K_I)
    if not 0.0 < settle < 1.0:
        raise ParameterError(f"settle must be in (0, 1), got {settle!r}")
    discriminant = K_P * K_P - 4.0 * K_I
    slowest = (K_P - math.sqrt(discriminant)) / 2.0 if discriminant > 0.0 else K_P / 2.0
    step = 1e-3
    grid = np.arange(0.0, 20.0 / slowest + step, step)
    outside = np.flatnonzero(np.abs(pitch_error_ratio(grid, K_P, K_I)) > settle)
    last = int(outside[-1])
    return float(
        brentq(
            lambda time: float(np.abs(pitch_error_ratio(time, K_P, K_I))) - settle,
            grid[last],
            grid[last + 1],
            xtol=1e-12,
        )
    )


@dataclass(frozen=True)
class PitchServoTransition(TransitionModel):
    """Every wheel comes down and lifts
    [`pitch_settle_time`][hybridkit_snake.transitions.pitch_settle_time] after its
    command.

    Args:
        K_P: The proportional gain of eq. (14) (``[hardware]``: 4 in section 5).
        K_I: Its integral gain (0.1 in section 5).
        settle: The fraction of the step within which a joint counts as arrived.
    """

    K_P: float
    K_I: float
    settle: float = 0.02

    def __post_init__(self) -> None:
        object.__setattr__(self, "_delay", pitch_settle_time(self.K_P, self.K_I, self.settle))

    @property
    def delay(self) -> float:
        """The settle time [s]."""
        return float(self.__dict__["_delay"])

    def on_delay(self, row: int) -> float:
        """The settle time."""
        return self.delay

    def off_delay(self, row: int) -> float:
        """The settle time."""
        return self.delay
