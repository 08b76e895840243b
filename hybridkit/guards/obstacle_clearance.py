r"""A moving obstacle kept clear of the robot's bodies, as a flow guard on its predicted
position.

The margin is the least surface clearance [m] between the model's collision bodies and
an obstacle disc (or ball) of radius $r_{ob}$ centred at $o(t)$, less a safety distance
$\delta$:

$$
\min_b \; d\bigl(o(t), C_b(q)\bigr) - r_b - r_{ob} - \delta ,
$$

with $C_b$ a capsule's centre segment (radius $r_b$: the distance from a point to a
segment) or a planar box's rectangle (the signed distance from a point to it, negative
inside: [`convex_clearances`][hybridkit.kinematics.geometry.convex_clearances]). In a
prediction of eq. (13) the obstacle is where the prediction policy puts it
([`predicted`][hybridkit.guards.obstacle_clearance.ObstacleClearanceGuard.predicted]:
frozen, or moved on at its measured velocity), so a candidate whose predicted body meets
the predicted obstacle within the horizon is rejected there, by name, instead of being
ranked. Its compiled form reads the obstacle's centre as run-time parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.geometry import _body_core, convex_clearance, segment_distance
from hybridkit.compiled.marker import kernel
from hybridkit.errors import DimensionError, ModelDefinitionError, ParameterError
from hybridkit.guards.base import FlowGuard
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.geometry import box_corners, convex_clearances
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.parameters import ParameterSource, PredictionPolicy, predicted_source
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import BoolArray, FloatArray, IntArray


@dataclass(frozen=True)
class ObstacleClearanceGuard(FlowGuard):
    """The least clearance between the robot's bodies and a moving obstacle (module doc).

    Args:
        model: A compiled model declaring collision bodies.
        obstacle: Supplies the obstacle's centre ``o(t)`` (``model.dimension`` values).
        obstacle_radius: ``r_ob`` [m], >= 0.
        safety: ``delta`` [m], >= 0: how much clearance the guard keeps in hand.
        name: For reports.

    Raises:
        ModelDefinitionError: for a model without collision bodies.
        DimensionError: for an obstacle centre of the wrong length.
        ParameterError: for a negative or non-finite radius or safety distance.
    """

    model: CompiledModel
    obstacle: ParameterSource
    obstacle_radius: float
    safety: float = 0.0
    name: str = "obstacle clearance (predicted)"

    def __post_init__(self) -> None:
        if not self.model.collision_body_names:
            raise ModelDefinitionError(
                [f"model {self.model.name!r} declares no collision bodies to keep clear"]
            )
        for label in ("obstacle_radius", "safety"):
            value = getattr(self, label)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0.0)
            ):
                raise ParameterError(f"{label} = {value!r} m, expected a finite number >= 0")
        shape = np.shape(self.obstacle.at(0.0))
        if shape != (self.model.dimension,):
            raise DimensionError("obstacle centre", f"({self.model.dimension},)", shape)

    @property
    def _boxes(self) -> np.ndarray:
        return np.array([shape == "box" for shape in self.model.collision_shapes], dtype=bool)

    def clearances(self, q: FloatArray, t: float) -> FloatArray:
        """Each body's clearance from the obstacle at ``q`` and ``t``, ``(S,)`` [m]
        (the safety distance not taken off)."""
        ends = self.model.unchecked.collision_ends(q)
        return self._clearances(ends, np.asarray(self.obstacle.at(t), dtype=float))

    def _clearances(self, ends: FloatArray, centre: FloatArray) -> FloatArray:
        """Clearances ``(..., S)`` of bodies ``ends`` ``(..., 2 S, d)`` from ``centre``."""
        count = len(self.model.collision_body_names)
        starts, finishes = ends[..., :count, :], ends[..., count:, :]
        edges = finishes - starts
        lengths = np.sum(edges * edges, axis=-1)
        along = np.sum((centre - starts) * edges, axis=-1)
        s = np.clip(along / np.where(lengths > 0.0, lengths, 1.0), 0.0, 1.0)
        offset = centre - (starts + s[..., None] * edges)
        result: FloatArray = np.sqrt(np.sum(offset * offset, axis=-1)) - self.model.collision_radii
        boxes = self._boxes
        if boxes.any():
            corners = box_corners(
                starts[..., boxes, :], finishes[..., boxes, :], self.model.collision_radii[boxes]
            )
            point = np.broadcast_to(centre[:2], corners.shape)
            result[..., boxes] = convex_clearances(corners, point)
        return result - self.obstacle_radius

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """The least clearance less the safety distance [m]."""
        return float(self.clearances(kinematics.q, t).min() - self.safety)

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """The margins of ``M`` candidates at ``t``."""
        ends = self.model.unchecked.collision_ends_batch(np.ascontiguousarray(batch.q.T))
        centre = np.asarray(self.obstacle.at(t), dtype=float)
        result: FloatArray = self._clearances(ends, centre).min(axis=-1) - self.safety
        return result

    def explain(self, kinematics: ModeKinematics, t: float) -> str:
        """The body nearest the obstacle."""
        clearances = self.clearances(kinematics.q, t)
        b = int(np.argmin(clearances))
        return f"{self.model.collision_body_names[b]}, clearance {clearances[b]:.4g} m"

    def predicted(self, t_now: float, policy: PredictionPolicy) -> ObstacleClearanceGuard:
        """The same guard with the obstacle predicted from ``t_now`` under ``policy``."""
        return replace(self, obstacle=predicted_source(self.obstacle, t_now, policy))

    def compiled_form(self) -> CompiledTerm:
        """[`obstacle_clearance_kernel`][hybridkit.guards.obstacle_clearance.obstacle_clearance_kernel]
        with ``constants = [N, r_ob + delta, radii (N), boxes (N, 1 for a box)]`` and the
        obstacle's centre as its parameters."""
        model = self.model
        boxes = self._boxes.astype(float)
        constants = np.concatenate(
            [
                [len(model.collision_body_names), self.obstacle_radius + self.safety],
                model.collision_radii,
                boxes,
            ]
        )
        return CompiledTerm(
            obstacle_clearance_kernel,
            constants,
            needs_bodies=True,
            parameters=self.obstacle,
            parameter_count=model.dimension,
        )


@kernel(allocates=False)
def obstacle_clearance_kernel(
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
    p: FloatArray,
) -> float:
    """The compiled form ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], flow
    guard reading parameters): the least clearance of the bodies ``ends`` ``(2 N, d)``
    from the obstacle centred at ``p``, less its radius and the safety distance."""
    bodies, reach = int(constants[0]), constants[1]
    radii, boxes = 2, 2 + bodies
    dimension = ends.shape[1]
    d1, d2 = work[:dimension], work[dimension : 2 * dimension]
    cores = work[2 * dimension : 2 * dimension + 16].reshape((2, 4, 2))
    margin = np.inf
    for i in range(bodies):
        radius = constants[radii + i]
        if constants[boxes + i] > 0.5:
            _body_core(ends, bodies, i, radius, True, cores[0])
            for k in range(4):
                cores[1, k, 0] = p[0]
                cores[1, k, 1] = p[1]
            gap = convex_clearance(cores[0], cores[1])
        else:
            gap = segment_distance(p, p, ends[i], ends[bodies + i], d1, d2) - radius
        margin = min(margin, gap)
    result: float = margin - reach
    return result
