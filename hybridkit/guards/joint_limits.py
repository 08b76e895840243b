"""Joint limits: every actuated coordinate within its bounds, as a flow guard.

The margin is the least distance [rad, or the coordinate's unit] of any ``phi_i`` to
the nearer of its bounds, ``min_i min(phi_i - lower_i, upper_i - phi_i)``: negative once
a joint is past a limit. As a flow guard it rejects every prediction of eq. (13) that
drives a joint past its limit; as a stop guard it ends a run at the instant one gets
there, naming the joint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.marker import kernel
from hybridkit.errors import DimensionError, ParameterError
from hybridkit.guards.base import FlowGuard
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import BoolArray, FloatArray, IntArray


def _bounds(name: str, value: ArrayLike, count: int) -> FloatArray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(count, float(array))
    if array.shape != (count,):
        raise DimensionError(
            name, f"a number or ({count},), one per actuated coordinate", array.shape
        )
    if np.any(np.isnan(array)):
        raise ParameterError(f"{name} must not be NaN, got {value!r}")
    return array


@dataclass(frozen=True, init=False)
class JointLimitGuard(FlowGuard):
    """``lower_i <= phi_i <= upper_i`` for every actuated coordinate (see the module doc).

    Args:
        model: The compiled model (for the number and names of the coordinates).
        upper: The upper bounds, one number for all or one per coordinate; ``inf``
            leaves a side free.
        lower: The lower bounds; ``-upper`` if None (symmetric limits).
        name: For reports and result columns.

    Raises:
        ParameterError: for NaN bounds or ``lower >= upper`` for some coordinate.
        DimensionError: for bounds of the wrong length.
    """

    n_w: int
    phi_names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    name: str

    #: The margin depends on ``phi`` alone, not on the rows: a failure holds in every mode.
    shrinks_with_rows = True

    def __init__(
        self,
        model: CompiledModel,
        upper: ArrayLike,
        lower: ArrayLike | None = None,
        name: str = "joint limits",
    ) -> None:
        high = _bounds("upper", upper, model.n_phi)
        low = -high if lower is None else _bounds("lower", lower, model.n_phi)
        bad = [
            f"{n}: [{lo}, {hi}]"
            for n, lo, hi in zip(model.phi_names, low, high, strict=True)
            if not lo < hi
        ]
        if bad:
            raise ParameterError(
                f"joint limits need lower < upper for every coordinate; got {', '.join(bad)}"
            )
        object.__setattr__(self, "n_w", model.n_w)
        object.__setattr__(self, "phi_names", model.phi_names)
        object.__setattr__(self, "lower", low)
        object.__setattr__(self, "upper", high)
        object.__setattr__(self, "name", name)

    def margins(self, phi: FloatArray) -> FloatArray:
        """Per-coordinate margins ``min(phi - lower, upper - phi)``, shape of ``phi``."""
        result: FloatArray = np.minimum(phi - self.lower, self.upper - phi)
        return result

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """The least margin of any coordinate."""
        return float(self.margins(kinematics.q[self.n_w :]).min())

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Margins of ``M`` candidates."""
        result: FloatArray = self.margins(batch.q[:, self.n_w :]).min(axis=1)
        return result

    def compiled_form(self) -> CompiledTerm:
        """[`joint_limits_kernel`][hybridkit.guards.joint_limits.joint_limits_kernel]
        with ``constants = [lower..., upper...]``."""
        return CompiledTerm(joint_limits_kernel, np.concatenate([self.lower, self.upper]))

    def explain(self, kinematics: ModeKinematics, t: float) -> str:
        """The coordinate nearest its limit, with its value and that limit."""
        phi = kinematics.q[self.n_w :]
        margins = self.margins(phi)
        i = int(np.argmin(margins))
        side = "lower" if phi[i] - self.lower[i] <= self.upper[i] - phi[i] else "upper"
        limit = self.lower[i] if side == "lower" else self.upper[i]
        return (
            f"{self.phi_names[i]} = {phi[i]:.4g} ({math.degrees(phi[i]):.1f} deg) at its "
            f"{side} limit {limit:.4g} ({math.degrees(limit):.1f} deg)"
        )


@kernel(allocates=False)
def joint_limits_kernel(
    q: FloatArray,
    det: float,
    mask: FloatArray,
    constants: FloatArray,
    support: FloatArray,
    centre: FloatArray,
    ends: FloatArray,
    work: FloatArray,
    indices: IntArray,
    flags: BoolArray,
) -> float:
    """The compiled form ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], flow
    guard): ``constants = [lower (n_phi), upper (n_phi)]``; the least margin of any
    coordinate."""
    n_phi = constants.shape[0] // 2
    n_w = q.shape[0] - n_phi
    margin = np.inf
    for i in range(n_phi):
        low, high = constants[i], constants[n_phi + i]
        margin = min(margin, q[n_w + i] - low, high - q[n_w + i])
    return margin
