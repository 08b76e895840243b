r"""One step of the classical fourth-order Runge-Kutta method, with its stability test.

[`RK4_STABILITY_LIMIT`][hybridkit.compiled.integration.RK4_STABILITY_LIMIT] and
[`rk4_step`][hybridkit.compiled.integration.rk4_step] serve both predictions of eq.
(13): the numpy path applies the same rule to a batch
([`hybridkit.prediction`][hybridkit.prediction]), the compiled candidate loop calls
[`rk4_step`][hybridkit.compiled.integration.rk4_step] once per step.
"""

from __future__ import annotations

import math

import numpy as np

from hybridkit.compiled.marker import kernel
from hybridkit.validation import FloatArray

RK4_STABILITY_LIMIT = 2.785
"""Where the classical RK4 method's stability region meets the negative real axis,
``|h lambda|`` (Hairer & Wanner, *Solving ODEs II*, section IV.2)."""


@kernel(allocates=False)
def rk4_step(
    phi: FloatArray,
    h: float,
    k1: FloatArray,
    k2: FloatArray,
    k3: FloatArray,
    k4: FloatArray,
    trial: FloatArray,
) -> tuple[float, bool]:
    r"""``trial = phi + h/6 (k1 + 2 k2 + 2 k3 + k4)``; returns the stiffness estimate
    $|h\lambda| \approx 2\|k_3 - k_2\| / \|k_2 - k_1\|$ (0 where the stages agree to
    rounding, infinite where it is not finite) and whether ``trial`` is finite."""
    first = 0.0
    second = 0.0
    scale = 0.0
    finite = True
    for i in range(phi.shape[0]):
        first += (k2[i] - k1[i]) ** 2
        second += (k3[i] - k2[i]) ** 2
        scale += k1[i] ** 2
        trial[i] = phi[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        finite = finite and math.isfinite(trial[i])
    first, second, scale = math.sqrt(first), math.sqrt(second), math.sqrt(scale)
    stiffness = 0.0
    if first > 1e-9 * max(scale, 1e-12):
        stiffness = 2.0 * second / first
    if not math.isfinite(stiffness):
        stiffness = np.inf
    return stiffness, finite
