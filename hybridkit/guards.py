"""Guards: signed margins that decide which switches and predicted flows are allowed.

A guard returns a margin; ``margin >= 0`` means satisfied, and its size says by how
much. Two kinds:

- a :class:`SwitchGuard` is checked once, at a switching instant :math:`t_k`, on the
  state and the ``(source, target)`` modes, like eq. (10);
- a :class:`FlowGuard` is checked along a predicted trajectory in one mode, like
  eqs. (11) and (12).

The generic guards of the paper live here: :class:`CommonSupportGuard` (eq. (10)),
:class:`SupportPolygonGuard` (eq. (11)) and :class:`DeterminantGuard` (eq. (12)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from hybridkit.batch_kinematics import BatchKinematics
from hybridkit.kinematics import ModeKinematics
from hybridkit.modes import Mode
from hybridkit.support_polygon import support_margin, support_margins_batch
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray, finite_float


@dataclass(frozen=True)
class GuardViolation:
    """A guard that failed: its name, its margin, when and where."""

    guard: str
    margin: float
    time: float
    where: str

    def __str__(self) -> str:
        return (
            f"{self.guard} violated, margin {self.margin:.4g} at t = {self.time:.6g} s "
            f"({self.where})"
        )


@runtime_checkable
class SwitchGuard(Protocol):
    """A condition on a switch ``source -> target`` at one instant."""

    @property
    def name(self) -> str:
        """What the guard checks, for reports (``"eq. (10) ..."``)."""
        ...

    def margin(self, q: FloatArray, t: float, source: Mode, target: Mode) -> float:
        """Signed margin at the switching instant; >= 0 means allowed."""
        ...


@runtime_checkable
class FlowGuard(Protocol):
    """A condition on the flow in one mode, checked at each predicted sample."""

    @property
    def name(self) -> str:
        """What the guard checks, for reports (``"eq. (12) ..."``)."""
        ...

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """Signed margin at one sample; >= 0 means allowed."""
        ...


@dataclass(frozen=True)
class DeterminantGuard:
    """Eq. (12): ``det(A~^T A~) > c_s``; margin ``det(A~^T A~) - c_s``.

    Args:
        c_s: The minimal admissible determinant (the paper's ``c_s``).
    """

    c_s: float
    name: str = "eq. (12) det(A~^T A~) > c_s"

    def __post_init__(self) -> None:
        finite_float("c_s", self.c_s)

    #: Removing rows can only lower ``det(A~^T A~)`` (the Gram matrix loses a positive
    #: semi-definite term), so a failure holds for every subset of the rows.
    shrinks_with_rows = True

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """``det(A~^T A~) - c_s``."""
        return kinematics.det - self.c_s

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Margins of ``M`` candidates."""
        result: FloatArray = batch.det - self.c_s
        return result


@dataclass(frozen=True)
class SupportPolygonGuard:
    """Eq. (11): the centre of gravity inside the support polygon of the mode's rows.

    The margin is the signed distance [m] from the centre of gravity to the polygon's
    boundary (:func:`~hybridkit.support_polygon.support_margin`).
    """

    model: CompiledModel
    name: str = "eq. (11) CoG in support polygon"

    #: Fewer rows, fewer contacts, a smaller polygon: a failure holds for every subset.
    shrinks_with_rows = True

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """Signed distance of the CoG to the support polygon of ``kinematics.mode``."""
        return grounded_support_margin(self.model, kinematics.q, kinematics.mode.active)

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Margins of ``M`` candidates (vectorised, no hulls)."""
        points = self.model.raw.support_points_batch(batch.q.T)
        centres = self.model.raw.center_of_gravity_batch(batch.q.T)
        active = batch.masks[:, self.model.support_point_rows] > 0.5
        return support_margins_batch(points, active, centres)


@dataclass(frozen=True)
class CommonSupportGuard:
    """Eq. (10): the CoG inside the support polygon of the rows active before *and* after.

    At :math:`t_k` the rows in :math:`c(t_k) \\cap c(t_{k-1})` are on the ground
    throughout the switch; the centre of gravity must lie in their support polygon.
    """

    model: CompiledModel
    name: str = "eq. (10) CoG in common support polygon"

    #: The margin depends on ``source.active & target.active`` only, and shrinks with it.
    shrinks_with_rows = True

    def margin(self, q: FloatArray, t: float, source: Mode, target: Mode) -> float:
        """Signed distance of the CoG to the polygon of ``source.active & target.active``."""
        return grounded_support_margin(self.model, q, source.active & target.active)


def grounded_support_margin(model: CompiledModel, q: FloatArray, rows: frozenset[int]) -> float:
    """Signed distance [m] of the model's CoG to the support polygon of ``rows``."""
    points = model.raw.support_points(q)
    selected = points[[i for i, r in enumerate(model.support_point_rows) if r in rows]]
    return support_margin(model.center_of_gravity(q), selected)
