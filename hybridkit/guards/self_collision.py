"""Self-collision: the model's capsule bodies kept apart, as a flow guard.

A model declares collision bodies, segments between points of ``q`` widened by a radius
with round ends (capsules, discs) or flat ones (planar boxes: a wheel seen from above)
([`add_collision_body`][hybridkit.symbolic.model.KinematicModel.add_collision_body]),
which pairs may touch
([`allow_contact`][hybridkit.symbolic.model.KinematicModel.allow_contact]) and which
bodies outside the all-pairs rule to check against each other
([`check_pair`][hybridkit.symbolic.model.KinematicModel.check_pair]). The margin is the
least surface clearance [m] over the pairs checked,

$$
\\min_{(i, j)} \\; d(C_i, C_j) - r_i - r_j ,
$$

with $C$ a capsule's centre segment (radius $r$) or a box's rectangle (radius 0) and $d$
their signed distance: between two segments
[`segment_pair_distances`][hybridkit.kinematics.geometry.segment_pair_distances]; with a
box [`convex_clearances`][hybridkit.kinematics.geometry.convex_clearances], negative by
the depth of an overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.geometry import body_pair_clearance, segment_distance
from hybridkit.compiled.marker import kernel
from hybridkit.errors import ModelDefinitionError, ParameterError
from hybridkit.guards.base import FlowGuard
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.geometry import box_corners, convex_clearances, segment_pair_distances
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import BoolArray, FloatArray, IntArray


def pair_clearances(
    model: CompiledModel, ends: FloatArray, pairs: np.ndarray | None = None
) -> FloatArray:
    """Surface clearance [m] of every pair in ``model.collision_pairs`` (or of those
    where the boolean mask ``pairs`` is true).

    ``ends`` is ``collision_ends`` of one configuration ``(2 S, dimension)`` or of ``M``
    configurations ``(M, 2 S, dimension)``; the result is ``(P,)`` or ``(M, P)``.

    For one configuration every pair is computed and the last configuration's
    clearances are kept: a simulation's sample asks the self-collision guard and the
    channels of some of the pairs at the same ``q``, each then a lookup.
    """
    if ends.ndim == 2:
        layout, key = _layout(model, None), ends.tobytes()
        last = _LAST_CONFIGURATION[0]  # one tuple: a thread replacing it meanwhile is harmless
        if last is not None and last[0] is layout and last[1] == key:
            every = last[2]
        else:
            every = _clearances(layout, ends)
            _LAST_CONFIGURATION[0] = (layout, key, every)
        chosen: FloatArray = every.copy() if pairs is None else every[pairs]
        return chosen
    return _clearances(_layout(model, pairs), ends)


_LAST_CONFIGURATION: list[tuple[_PairLayout, bytes, FloatArray] | None] = [None]
"""The layout, the ``ends`` bytes and the clearances of the last single configuration."""


def _clearances(layout: _PairLayout, ends: FloatArray) -> FloatArray:
    """The clearances of ``layout``'s pairs from ``ends``."""
    count = layout.bodies
    starts, finishes = ends[..., :count, :], ends[..., count:, :]
    result: FloatArray = np.empty((*ends.shape[:-2], layout.size))
    if layout.round_first.size:
        first, second = layout.round_first, layout.round_second
        result[..., layout.rounded] = (
            segment_pair_distances(
                starts[..., first, :],
                finishes[..., first, :],
                starts[..., second, :],
                finishes[..., second, :],
            )
            - layout.round_radii
        )
    if layout.boxed.size:
        cores = _cores(starts, finishes, layout)  # (..., B, 4, 2): the bodies boxed pairs use
        gaps = convex_clearances(
            cores[..., layout.box_first, :, :], cores[..., layout.box_second, :, :]
        )
        result[..., layout.boxed] = gaps - layout.box_radii
    return result


@dataclass(frozen=True)
class _PairLayout:
    """What [`pair_clearances`][hybridkit.guards.self_collision.pair_clearances] indexes
    by, for one model and one choice of pairs: made once."""

    bodies: int
    size: int
    rounded: IntArray  # positions in the result of the pairs of two capsules
    round_first: IntArray
    round_second: IntArray
    round_radii: FloatArray  # r_i + r_j
    boxed: IntArray  # positions of the pairs with a box: planar polygons
    core_bodies: IntArray  # the bodies those pairs use
    core_boxes: BoolArray  # which of them are boxes
    core_radii: FloatArray  # their radii (a box's half width)
    box_first: IntArray  # into core_bodies
    box_second: IntArray
    box_radii: FloatArray  # the capsules' radii of those pairs (a box's core is itself)


_LAYOUTS: dict[tuple[object, ...], _PairLayout] = {}


def _layout(model: CompiledModel, pairs: np.ndarray | None) -> _PairLayout:
    """The layout of ``model``'s bodies and chosen pairs, by what it is made of."""
    memo = (
        tuple(model.collision_shapes),
        np.asarray(model.collision_radii, dtype=float).tobytes(),
        np.asarray(model.collision_pairs).tobytes(),
        None if pairs is None else np.asarray(pairs, dtype=bool).tobytes(),
    )
    layout = _LAYOUTS.get(memo)
    if layout is None:
        if len(_LAYOUTS) >= 256:  # a bound for processes that build many models
            _LAYOUTS.clear()
        layout = _LAYOUTS[memo] = _new_layout(model, pairs)
    return layout


def _new_layout(model: CompiledModel, pairs: np.ndarray | None) -> _PairLayout:
    chosen = model.collision_pairs if pairs is None else model.collision_pairs[pairs]
    first, second = chosen[:, 0], chosen[:, 1]
    radii = model.collision_radii
    boxes = np.array([shape == "box" for shape in model.collision_shapes], dtype=bool)
    boxed = boxes[first] | boxes[second]
    used = np.unique(chosen[boxed])
    position = np.full(len(boxes), -1)
    position[used] = np.arange(used.size)
    core_radii = np.where(boxes, 0.0, radii)
    box_first, box_second = first[boxed], second[boxed]
    return _PairLayout(
        bodies=len(model.collision_body_names),
        size=first.size,
        rounded=np.flatnonzero(~boxed),
        round_first=first[~boxed],
        round_second=second[~boxed],
        round_radii=radii[first[~boxed]] + radii[second[~boxed]],
        boxed=np.flatnonzero(boxed),
        core_bodies=used,
        core_boxes=boxes[used],
        core_radii=radii[used],
        box_first=position[box_first],
        box_second=position[box_second],
        box_radii=core_radii[box_first] + core_radii[box_second],
    )


def _cores(starts: FloatArray, ends: FloatArray, layout: _PairLayout) -> FloatArray:
    """The used bodies' cores as four planar vertices: a box's corners, a capsule's
    segment (its two ends, each twice)."""
    starts, ends = starts[..., layout.core_bodies, :], ends[..., layout.core_bodies, :]
    corners = box_corners(starts, ends, layout.core_radii)
    if layout.core_boxes.all():
        return corners
    segments = np.stack([starts, ends, ends, starts], axis=-2)
    result: FloatArray = np.where(layout.core_boxes[:, None, None], corners, segments)
    return result


@dataclass(frozen=True)
class SelfCollisionGuard(FlowGuard):
    """The least clearance between collision bodies that may not touch (module doc).

    Args:
        model: A compiled model declaring collision bodies and at least one pair.
        name: For reports and result columns.
        pairs: The indices into ``model.collision_pairs`` of the pairs to check (a
            robot's wheels alone, say); every pair when None.

    Raises:
        ModelDefinitionError: when the model has no pair of bodies to keep apart.
        ParameterError: for ``pairs`` empty, repeated or outside the model's pairs.
    """

    model: CompiledModel
    name: str = "self-collision (two bodies touch)"
    pairs: tuple[int, ...] | None = None

    #: The margin depends on the shape alone, not on the rows: a failure holds in every mode.
    shrinks_with_rows = True

    def __post_init__(self) -> None:
        count = len(self.model.collision_pairs)
        if count == 0:
            raise ModelDefinitionError(
                [
                    f"model {self.model.name!r} has no pair of collision bodies to keep apart "
                    f"(bodies: {list(self.model.collision_body_names)}); declare them with "
                    "KinematicModel.add_collision_body"
                ]
            )
        if self.pairs is not None:
            chosen = tuple(int(k) for k in self.pairs)
            if (
                not chosen
                or len(set(chosen)) != len(chosen)
                or not all(0 <= k < count for k in chosen)
            ):
                raise ParameterError(
                    f"pairs must be distinct indices into the model's {count} collision "
                    f"pairs (0..{count - 1}), at least one, got {self.pairs!r}"
                )
            object.__setattr__(self, "pairs", chosen)

    @property
    def checked(self) -> IntArray:
        """The index pairs of bodies this guard checks, ``(K, 2)``."""
        pairs = self.model.collision_pairs
        result: IntArray = pairs if self.pairs is None else pairs[list(self.pairs)]
        return result

    def _mask(self) -> np.ndarray | None:
        if self.pairs is None:
            return None
        mask = np.zeros(len(self.model.collision_pairs), dtype=bool)
        mask[list(self.pairs)] = True
        return mask

    def clearances(self, q: FloatArray) -> FloatArray:
        """Clearance of every checked pair at ``q``, ``(K,)`` [m]."""
        return pair_clearances(self.model, self.model.unchecked.collision_ends(q), self._mask())

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """The least clearance [m]."""
        return float(self.clearances(kinematics.q).min())

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Least clearances of ``M`` candidates."""
        ends = self.model.unchecked.collision_ends_batch(np.ascontiguousarray(batch.q.T))
        result: FloatArray = pair_clearances(self.model, ends, self._mask()).min(axis=1)
        return result

    def compiled_form(self) -> CompiledTerm:
        """[`self_collision_kernel`][hybridkit.guards.self_collision.self_collision_kernel]
        with ``constants = [K, N, pairs (2 K), radii (N), boxes (N, 1 for a box)]`` for
        the ``K`` checked pairs of the model's ``N`` bodies."""
        model = self.model
        checked = self.checked
        boxes = [1.0 if shape == "box" else 0.0 for shape in model.collision_shapes]
        constants = np.concatenate(
            [
                [len(checked), len(model.collision_body_names)],
                np.ravel(checked),
                model.collision_radii,
                boxes,
            ]
        )
        return CompiledTerm(self_collision_kernel, constants, needs_bodies=True)

    def explain(self, kinematics: ModeKinematics, t: float) -> str:
        """The pair with the least clearance."""
        clearances = self.clearances(kinematics.q)
        k = int(np.argmin(clearances))
        i, j = self.checked[k]
        names = self.model.collision_body_names
        return f"{names[i]} and {names[j]}, clearance {clearances[k]:.4g} m"


@kernel(allocates=False)
def self_collision_kernel(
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
    guard): the least clearance of the checked pairs (constants as
    [`SelfCollisionGuard.compiled_form`][hybridkit.guards.self_collision.SelfCollisionGuard.compiled_form]
    lays them out), from ``ends`` ``(2 N, d)``."""
    pairs, bodies = int(constants[0]), int(constants[1])
    radii, boxes = 2 + 2 * pairs, 2 + 2 * pairs + bodies
    dimension = ends.shape[1]
    d1, d2 = work[:dimension], work[dimension : 2 * dimension]
    cores = work[2 * dimension : 2 * dimension + 16].reshape((2, 4, 2))
    margin = np.inf
    for k in range(pairs):
        i, j = int(constants[2 + 2 * k]), int(constants[3 + 2 * k])
        radius_i, radius_j = constants[radii + i], constants[radii + j]
        box_i, box_j = constants[boxes + i] > 0.5, constants[boxes + j] > 0.5
        if box_i or box_j:
            gap = body_pair_clearance(ends, bodies, i, j, radius_i, radius_j, box_i, box_j, cores)
        else:
            gap = (
                segment_distance(ends[i], ends[bodies + i], ends[j], ends[bodies + j], d1, d2)
                - radius_i
                - radius_j
            )
        margin = min(margin, gap)
    return margin
