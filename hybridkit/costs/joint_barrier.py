r"""A joint-range barrier: a cost that grows without bound at the joint limits.

$$
V = w \sum_i \left( \frac{c_i^2}{(u_i - \phi_i)(\phi_i - l_i)} - 1 \right),
\qquad c_i = \frac{u_i - l_i}{2},
$$

zero with every joint at the centre of its range, positive elsewhere inside, and
infinite at a limit. As a null-space term of eq. (5) (with $k_n < 0$) it turns the
joints back from their limits before the joint-limit guard has to refuse a mode. Outside
the range ``V`` is infinite with a zero gradient: a prediction reaching there is
rejected as a non-finite cost.
[`joint_barrier_kernel`][hybridkit.costs.joint_barrier.joint_barrier_kernel] is its
compiled form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.marker import kernel
from hybridkit.costs.base import Cost
from hybridkit.errors import ParameterError
from hybridkit.guards.joint_limits import JointLimitGuard
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.validation import FloatArray, IntArray, finite_float


@dataclass(frozen=True)
class JointLimitBarrierCost(Cost):
    """The barrier of the module doc over the bounds of a
    [`JointLimitGuard`][hybridkit.guards.joint_limits.JointLimitGuard].

    Args:
        limits: The joint limits (finite on both sides).
        weight: ``w`` > 0 [cost units].

    Raises:
        ParameterError: for an infinite bound or a weight that is not positive.
    """

    limits: JointLimitGuard
    weight: float = 1.0

    def __post_init__(self) -> None:
        if not (np.all(np.isfinite(self.limits.lower)) and np.all(np.isfinite(self.limits.upper))):
            raise ParameterError("a joint-range barrier needs finite lower and upper limits")
        if not finite_float("weight", self.weight) > 0.0:
            raise ParameterError(f"weight must be > 0, got {self.weight!r}")

    def compiled_terms(self) -> tuple[CompiledTerm, ...]:
        """[`joint_barrier_kernel`][hybridkit.costs.joint_barrier.joint_barrier_kernel]
        with ``constants = [weight, lower..., upper...]``."""
        constants = np.concatenate([[self.weight], self.limits.lower, self.limits.upper])
        return (CompiledTerm(joint_barrier_kernel, constants),)

    def _terms(self, phi: FloatArray) -> tuple[FloatArray, FloatArray]:
        low, high = self.limits.lower, self.limits.upper
        above, below = phi - low, high - phi
        half = (high - low) / 2.0
        inside = np.all((above > 0.0) & (below > 0.0), axis=-1)
        product = np.where((above > 0.0) & (below > 0.0), above * below, 1.0)
        values = self.weight * np.sum(half**2 / product - 1.0, axis=-1)
        # d/dphi of c^2 / (above * below) is -c^2 (below - above) / (above * below)^2
        gradient = self.weight * (-(half**2) * (below - above) / product**2)
        values = np.where(inside, values, np.inf)
        gradient = np.where(np.asarray(inside)[..., None], gradient, 0.0)
        return values, gradient

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``(V, dV/dq)``; ``dV/dw = 0``."""
        n_w = self.limits.n_w
        value, gradient = self._terms(kinematics.q[n_w:])
        return float(value), np.concatenate([np.zeros(n_w), gradient])

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """``(V, dV/dq)`` of ``M`` candidates."""
        n_w = self.limits.n_w
        values, gradient = self._terms(batch.q[:, n_w:])
        gradients = np.zeros(batch.q.shape)
        gradients[:, n_w:] = gradient
        return values, gradients


@kernel(allocates=False)
def joint_barrier_kernel(
    q: FloatArray,
    p: FloatArray,
    constants: FloatArray,
    count: int,
    active_rows: IntArray,
    At: FloatArray,
    det: float,
    factored: bool,
    L: FloatArray,
    dA: FloatArray,
    gradient: FloatArray,
    work: FloatArray,
) -> float:
    """The compiled form ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], cost
    term): ``constants = [weight, lower (n_phi), upper (n_phi)]``; infinite outside the
    range (gradient untouched)."""
    weight = constants[0]
    n_phi = (constants.shape[0] - 1) // 2
    n_w = q.shape[0] - n_phi
    total = 0.0
    for i in range(n_phi):
        low, high = constants[1 + i], constants[1 + n_phi + i]
        above, below = q[n_w + i] - low, high - q[n_w + i]
        if not (above > 0.0 and below > 0.0):
            return np.inf
        half = (high - low) / 2.0
        total += half * half / (above * below) - 1.0
    for i in range(n_phi):
        low, high = constants[1 + i], constants[1 + n_phi + i]
        above, below = q[n_w + i] - low, high - q[n_w + i]
        half = (high - low) / 2.0
        product = above * below
        gradient[n_w + i] += weight * (-(half * half) * (below - above) / (product * product))
    value: float = weight * total
    return value
