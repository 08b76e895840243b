r"""An obstacle term on surface clearance: the obstacle's and the bodies' sizes count.

$$
V = w \sum_b \frac{1}{c_b}, \qquad
c_b = \operatorname{dist}(o(t), S_b(q)) - r_b - r_{ob},
$$

over the model's capsule bodies (a segment $S_b$ widened by $r_b$; boxes, such as
wheels, are left to the guards) and an obstacle disc (or ball) of radius $r_{ob}$
centred at $o(t)$, a run-time parameter. Eq. (9)'s $a\sum_i 1/d_i$ measures between
centres, so a larger obstacle is no more repelling than a point; here the cost is
infinite where a body touches the obstacle. The gradient is exact: with $p^*$ the point
of $S_b$ nearest $o$ at parameter $s^*$, $\partial c_b/\partial q = -n^T((1 - s^*)
J_{start} + s^* J_{end})$ with $n = (o - p^*)/|o - p^*|$ (the envelope theorem), the
Jacobians generated from the symbolic model. Where a body touches ($c_b \le 0$) ``V`` is
infinite with a zero gradient.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybridkit.costs.base import Cost
from hybridkit.errors import DimensionError, ModelDefinitionError, ParameterError
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.parameters import ParameterSource, PredictionPolicy, predicted_source
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray, finite_float, non_negative_float


@dataclass(frozen=True)
class ObstacleClearanceCost(Cost):
    """The surface-clearance obstacle term of the module doc.

    Args:
        model: A compiled model declaring collision bodies.
        obstacle: Supplies the obstacle centre ``o(t)`` (``model.dimension`` values).
        obstacle_radius: ``r_ob`` [m], >= 0.
        weight: ``w`` > 0 [m].

    Raises:
        ModelDefinitionError: for a model without collision bodies.
        DimensionError: for an obstacle centre of the wrong length.
    """

    model: CompiledModel
    obstacle: ParameterSource
    obstacle_radius: float
    weight: float = 1.0
    _capsules: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.model.collision_body_names:
            raise ModelDefinitionError(
                [f"model {self.model.name!r} declares no collision bodies to measure from"]
            )
        non_negative_float("obstacle_radius", self.obstacle_radius)
        if not finite_float("weight", self.weight) > 0.0:
            raise ParameterError(f"weight must be > 0, got {self.weight!r}")
        shape = np.shape(self.obstacle.at(0.0))
        if shape != (self.model.dimension,):
            raise DimensionError("obstacle centre", f"({self.model.dimension},)", shape)
        capsules = np.array([k == "capsule" for k in self.model.collision_shapes], dtype=bool)
        object.__setattr__(self, "_capsules", capsules)

    def clearances(self, q: FloatArray, t: float) -> FloatArray:
        """``c_b`` of every body at ``q``, ``(S,)`` [m] (a box's as if it were a capsule)."""
        ends = self.model.unchecked.collision_ends(q)
        return self._clearances(ends, self.obstacle.at(t))[0]

    def _clearances(
        self, ends: FloatArray, centre: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Clearances ``(..., S)``, the nearest-point parameter ``s*`` and the unit
        normal from the body toward the obstacle ``(..., S, dimension)``."""
        count = len(self.model.collision_body_names)
        starts, finishes = ends[..., :count, :], ends[..., count:, :]
        edges = finishes - starts
        lengths = np.einsum("...i,...i->...", edges, edges)
        along = np.einsum("...i,...i->...", centre - starts, edges)
        s = np.clip(along / np.where(lengths > 0.0, lengths, 1.0), 0.0, 1.0)
        offset = centre - (starts + s[..., None] * edges)
        distance = np.sqrt(np.einsum("...i,...i->...", offset, offset))
        normal = offset / np.where(distance > 0.0, distance, 1.0)[..., None]
        clearance = distance - self.model.collision_radii - self.obstacle_radius
        return clearance, s, normal

    def _value_and_gradient(
        self, ends: FloatArray, jacobian: FloatArray, centre: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        count = len(self.model.collision_body_names)
        clearance, s, normal = self._clearances(ends, centre)
        clearance = np.where(self._capsules, clearance, np.inf)  # boxes do not count
        clear = np.asarray(clearance > 0.0)
        safe = np.where(clear, clearance, 1.0)
        values = np.where(clear.all(axis=-1), self.weight * np.sum(1.0 / safe, axis=-1), np.inf)
        # d c_b / dq = -n^T ((1 - s) J_start + s J_end): (..., S, n_q)
        blended = (1.0 - s)[..., None, None] * jacobian[..., :count, :, :] + s[
            ..., None, None
        ] * jacobian[..., count:, :, :]
        d_clearance = -np.einsum("...si,...siq->...sq", normal, blended)
        gradient = -self.weight * np.einsum("...s,...sq->...q", 1.0 / safe**2, d_clearance)
        touching_none = np.asarray(clear.all(axis=-1))
        gradient = np.where(touching_none[..., None], gradient, 0.0)
        return values, gradient

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``(V, dV/dq)`` at ``kinematics.q`` and the obstacle's centre at ``t``."""
        ends, jacobian = self.model.unchecked.collision_ends_with_jacobian(kinematics.q)
        value, gradient = self._value_and_gradient(ends, jacobian, self.obstacle.at(t))
        return float(value), gradient

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """``(V, dV/dq)`` of ``M`` candidates."""
        ends, jacobian = self.model.unchecked.collision_ends_with_jacobian_batch(
            np.ascontiguousarray(batch.q.T)
        )
        return self._value_and_gradient(ends, jacobian, self.obstacle.at(t))

    def predicted(self, t_now: float, policy: PredictionPolicy) -> ObstacleClearanceCost:
        """The same term with the obstacle predicted from ``t_now``."""
        return ObstacleClearanceCost(
            self.model,
            predicted_source(self.obstacle, t_now, policy),
            self.obstacle_radius,
            self.weight,
        )
