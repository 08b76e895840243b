r"""Eqs. (10) and (11): static stability, the centre of gravity in the support polygon.

The support polygon $P(q; c)$ is the convex hull of the support points of the grounded
rows $c$; the margin is the signed distance [m] from the centre of gravity to its
boundary
([`hybridkit.kinematics.support_polygon`][hybridkit.kinematics.support_polygon]).

- [`CommonSupportGuard`][hybridkit.guards.static_stability.CommonSupportGuard], eq.
  (10): at $t_k$, in the polygon of the rows grounded before *and* after the switch,
  $c(t_k) \cap c(t_{k-1})$ (compiled,
  [`common_support_kernel`][hybridkit.guards.static_stability.common_support_kernel]:
  every candidate of a decision in one call);
- [`SupportPolygonGuard`][hybridkit.guards.static_stability.SupportPolygonGuard], eq.
  (11): along the flow, in the polygon of the mode's rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.geometry import support_margin as support_margin_kernel
from hybridkit.compiled.marker import kernel
from hybridkit.guards.base import FlowGuard, SwitchGuard
from hybridkit.kinematics.batch import BatchKinematics, row_masks
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.kinematics.support_polygon import support_margin, support_margins_batch
from hybridkit.modes.space import Mode
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import BoolArray, FloatArray, IntArray


@dataclass(frozen=True)
class SupportPolygonGuard(FlowGuard):
    """Eq. (11): the centre of gravity inside the support polygon of the mode's rows."""

    model: CompiledModel
    name: str = "eq. (11) CoG in support polygon"

    #: Fewer rows, fewer contacts, a smaller polygon: a failure holds for every subset.
    shrinks_with_rows = True

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """Signed distance of the CoG to the support polygon of ``kinematics.mode``."""
        return grounded_support_margin(self.model, kinematics.q, kinematics.mode.active)

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Margins of ``M`` candidates (vectorised, no hulls)."""
        points = self.model.unchecked.support_points_batch(batch.q.T)
        centres = self.model.unchecked.center_of_gravity_batch(batch.q.T)
        active = batch.masks[:, self.model.support_point_rows] > 0.5
        return support_margins_batch(points, active, centres)

    def compiled_form(self) -> CompiledTerm:
        """[`support_polygon_kernel`][hybridkit.guards.static_stability.support_polygon_kernel]
        with ``constants`` = the row of each support point (``support_point_rows``)."""
        rows = np.asarray(self.model.support_point_rows, dtype=float)
        return CompiledTerm(support_polygon_kernel, rows, needs_support=True)


@kernel(allocates=False)
def support_polygon_kernel(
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
    guard) of eq. (11): ``constants`` are the support points' rows; a point supports
    where its row is on."""
    points = constants.shape[0]
    active = flags[:points]
    for i in range(points):
        active[i] = mask[int(constants[i])] > 0.5
    order = indices[: 2 * points + 2]
    hull = indices[2 * points + 2 : 4 * points + 4]
    margin: float = support_margin_kernel(
        support[:points], active, centre[0], centre[1], order, hull
    )
    return margin


@dataclass(frozen=True)
class CommonSupportGuard(SwitchGuard):
    """Eq. (10): the CoG inside the support polygon of the rows active before *and* after."""

    model: CompiledModel
    name: str = "eq. (10) CoG in common support polygon"

    #: The margin depends on ``source.active & target.active`` only, and shrinks with it.
    shrinks_with_rows = True

    def margin(self, q: FloatArray, t: float, source: Mode, target: Mode) -> float:
        """Signed distance of the CoG to the polygon of ``source.active & target.active``."""
        return grounded_support_margin(self.model, q, source.active & target.active)

    def margin_batch(
        self, q: FloatArray, t: float, source: Mode, targets: tuple[Mode, ...]
    ) -> FloatArray:
        """Margins of every ``source -> target`` at once (vectorised, no hulls): one
        polygon per distinct set of common rows."""
        if not targets:
            return np.zeros(0)
        points = self.model.unchecked.support_points(q)
        centre = self.model.unchecked.center_of_gravity(q)
        n_rows = self.model.n_constraints
        common = (row_masks(targets, n_rows) > 0.5) & (row_masks((source,), n_rows) > 0.5)
        distinct, which = np.unique(common, axis=0, return_inverse=True)
        active = distinct[:, self.model.support_point_rows]
        count = distinct.shape[0]
        margins = support_margins_batch(
            np.broadcast_to(points, (count, *points.shape)), active, np.tile(centre, (count, 1))
        )
        result: FloatArray = margins[which.ravel()]
        return result

    def compiled_form(self) -> CompiledTerm:
        """[`common_support_kernel`][hybridkit.guards.static_stability.common_support_kernel]
        with ``constants`` = the row of each support point (``support_point_rows``)."""
        rows = np.asarray(self.model.support_point_rows, dtype=float)
        return CompiledTerm(common_support_kernel, rows, needs_support=True)


@kernel(allocates=False)
def common_support_kernel(
    q: FloatArray,
    support: FloatArray,
    centre: FloatArray,
    source_mask: FloatArray,
    target_masks: FloatArray,
    constants: FloatArray,
    out: FloatArray,
    work: FloatArray,
    indices: IntArray,
    flags: BoolArray,
) -> None:
    """The compiled form ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], switch
    guard) of eq. (10): eq. (11)'s kernel on the rows on before and after each switch
    (``constants`` are the support points' rows; ``work`` holds the common rows' mask
    first)."""
    rows = source_mask.shape[0]
    common = work[:rows]
    for m in range(target_masks.shape[0]):
        for r in range(rows):
            common[r] = 1.0 if source_mask[r] > 0.5 and target_masks[m, r] > 0.5 else 0.0
        out[m] = support_polygon_kernel(
            q, 0.0, common, constants, support, centre, support, work[rows:], indices, flags
        )


def grounded_support_margin(model: CompiledModel, q: FloatArray, rows: frozenset[int]) -> float:
    """Signed distance [m] of the model's CoG to the support polygon of ``rows``."""
    points = model.unchecked.support_points(q)
    selected = points[[i for i, r in enumerate(model.support_point_rows) if r in rows]]
    return support_margin(model.center_of_gravity(q), selected)
