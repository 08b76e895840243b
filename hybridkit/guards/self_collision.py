"""Self-collision: the model's capsule bodies kept apart, as a flow guard.

A model declares collision bodies, segments between points of ``q`` widened by a
radius (:meth:`~hybridkit.symbolic.model.KinematicModel.add_collision_body`), and which
pairs may touch (:meth:`~hybridkit.symbolic.model.KinematicModel.allow_contact`). The
margin is the least surface clearance [m] over the other pairs,

.. math::  \\min_{(i, j)} \\; d(S_i, S_j) - r_i - r_j ,

with :math:`d` the least distance between the two segments
(:func:`hybridkit.geometry.segment_pair_distances`): negative once two bodies overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.batch_kinematics import BatchKinematics
from hybridkit.errors import ModelDefinitionError
from hybridkit.geometry import segment_pair_distances
from hybridkit.guards.base import FlowGuard
from hybridkit.kinematics import ModeKinematics
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


def pair_clearances(model: CompiledModel, ends: FloatArray) -> FloatArray:
    """Surface clearance [m] of every pair in ``model.collision_pairs``.

    ``ends`` is ``collision_ends`` of one configuration ``(2 S, dimension)`` or of ``M``
    configurations ``(M, 2 S, dimension)``; the result is ``(P,)`` or ``(M, P)``.
    """
    count = len(model.collision_body_names)
    starts, finishes = ends[..., :count, :], ends[..., count:, :]
    first, second = model.collision_pairs[:, 0], model.collision_pairs[:, 1]
    distances = segment_pair_distances(
        starts[..., first, :],
        finishes[..., first, :],
        starts[..., second, :],
        finishes[..., second, :],
    )
    radii = model.collision_radii
    result: FloatArray = distances - radii[first] - radii[second]
    return result


@dataclass(frozen=True)
class SelfCollisionGuard(FlowGuard):
    """The least clearance between collision bodies that may not touch (module doc).

    Args:
        model: A compiled model declaring collision bodies and at least one pair.
        name: For reports and result columns.

    Raises:
        ModelDefinitionError: when the model has no pair of bodies to keep apart.
    """

    model: CompiledModel
    name: str = "self-collision (two bodies touch)"

    #: The margin depends on the shape alone, not on the rows: a failure holds in every mode.
    shrinks_with_rows = True

    def __post_init__(self) -> None:
        if len(self.model.collision_pairs) == 0:
            raise ModelDefinitionError(
                [
                    f"model {self.model.name!r} has no pair of collision bodies to keep apart "
                    f"(bodies: {list(self.model.collision_body_names)}); declare them with "
                    "KinematicModel.add_collision_body"
                ]
            )

    def clearances(self, q: FloatArray) -> FloatArray:
        """Clearance of every checked pair at ``q``, ``(P,)`` [m]."""
        return pair_clearances(self.model, self.model.unchecked.collision_ends(q))

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """The least clearance [m]."""
        return float(self.clearances(kinematics.q).min())

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Least clearances of ``M`` candidates."""
        ends = self.model.unchecked.collision_ends_batch(np.ascontiguousarray(batch.q.T))
        result: FloatArray = pair_clearances(self.model, ends).min(axis=1)
        return result

    def explain(self, kinematics: ModeKinematics, t: float) -> str:
        """The pair with the least clearance."""
        clearances = self.clearances(kinematics.q)
        k = int(np.argmin(clearances))
        i, j = self.model.collision_pairs[k]
        names = self.model.collision_body_names
        return f"{names[i]} and {names[j]}, clearance {clearances[k]:.4g} m"
