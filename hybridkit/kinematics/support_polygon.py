"""Support polygons and the signed margin of a point inside them (eqs. (10), (11)).

The support polygon $P(q; c)$ is the convex hull of the ground contacts of the grounded
set $c$; static stability asks the centre of gravity $C_G$ to lie in it.
[`support_margin`][hybridkit.kinematics.support_polygon.support_margin] returns the
signed distance of $C_G$ to the polygon's boundary [m]: positive inside, negative
outside, so a guard reports how far it is from failing. The hull comes from Qhull
(``scipy.spatial.ConvexHull``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from hybridkit.kinematics.geometry import segment_distances
from hybridkit.validation import FloatArray


def support_margin(point: FloatArray, contacts: FloatArray) -> float:
    """Signed distance [m] from ``point`` to the boundary of the hull of ``contacts``.

    Args:
        point: Shape ``(2,)``, the centre of gravity.
        contacts: Shape ``(k, 2)``, the contact points.

    Returns:
        The distance to the nearest edge, positive inside and negative outside. A
        degenerate polygon (fewer than three points, or all on one line) has no interior:
        the margin is minus the distance to it (zero on it). No contacts give ``-inf``.
    """
    if contacts.shape[0] == 0:
        return -np.inf
    if contacts.shape[0] >= 3:
        try:
            hull = ConvexHull(contacts)
        except QhullError:
            hull = None
        if hull is not None:
            # equations: unit outward normal n and offset b with n.x + b <= 0 inside
            signed = hull.equations[:, :2] @ point + hull.equations[:, 2]
            if np.all(signed <= 0.0):
                return float(-np.max(signed))
            vertices = contacts[hull.vertices]
            return -float(segment_distances(point, vertices, np.roll(vertices, -1, axis=0)).min())
    # degenerate: the hull is a segment (or a point); its extreme points along the line
    centred = contacts - contacts.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    along = centred @ direction
    start, end = contacts[np.argmin(along)], contacts[np.argmax(along)]
    return -float(segment_distances(point, start[None], end[None])[0])


def support_margins_batch(
    points: FloatArray, active: np.ndarray, centres: FloatArray
) -> FloatArray:
    """[`support_margin`][hybridkit.kinematics.support_polygon.support_margin] for ``M``
    point sets at once.

    Each set's hull is found by a gift-wrapping march vectorised over the sets (one step
    per hull vertex, each step over all points of all sets), then the margin is the
    least signed distance to the hull's edge lines when the centre is inside, and minus
    the distance to the nearest edge otherwise. A set whose march does not close (only
    in near-degenerate floating-point cases) is computed by
    [`support_margins_by_directions`][support_margins_by_directions], which is exact but
    costs ``O(P^3)``.

    Args:
        points: ``(M, P, 2)`` contact points.
        active: ``(M, P)`` booleans, the points that belong to each set.
        centres: ``(M, 2)`` the centres of gravity.

    Returns:
        ``(M,)`` signed distances [m]; ``-inf`` for a set with no point.
    """
    m, n_points = active.shape
    rows = np.arange(m)
    x = np.where(active, points[..., 0], np.inf)
    leftmost = x.min(axis=1)
    tied = active & (x == leftmost[:, None])
    start = np.where(tied, points[..., 1], np.inf).argmin(axis=1)
    current = start.copy()
    direction = np.tile([0.0, -1.0], (m, 1))  # leftmost point: the hull leaves downwards
    closed = ~active.any(axis=1)
    edges_from: list[np.ndarray] = []
    edges_to: list[np.ndarray] = []
    for _ in range(n_points + 1):
        if closed.all():
            break
        relative = points - points[rows, current][:, None, :]  # (M, P, 2)
        distance = np.hypot(relative[..., 0], relative[..., 1])
        usable = active & (distance > 1e-15)
        cross = direction[:, None, 0] * relative[..., 1] - direction[:, None, 1] * relative[..., 0]
        dot = direction[:, None, 0] * relative[..., 0] + direction[:, None, 1] * relative[..., 1]
        turn = np.arctan2(cross, dot)
        turn = np.where(turn < -1e-12, turn + 2.0 * np.pi, np.maximum(turn, 0.0))
        turn = np.where(usable, turn, np.inf)
        least = turn.min(axis=1)
        ties = usable & (turn <= least[:, None] + 1e-12)
        following = np.where(ties, distance, -np.inf).argmax(axis=1)
        stuck = ~usable.any(axis=1)  # a single distinct point
        moving = ~closed & ~stuck
        edges_from.append(np.where(moving, current, -1))
        edges_to.append(np.where(moving, following, -1))
        step = points[rows, following] - points[rows, current]
        length = np.hypot(step[:, 0], step[:, 1])
        direction = np.where(
            moving[:, None], step / np.where(length > 0, length, 1.0)[:, None], direction
        )
        current = np.where(moving, following, current)
        closed = closed | stuck | (moving & (current == start))
    result = _margins_from_edges(points, active, centres, edges_from, edges_to)
    unfinished = ~closed
    if unfinished.any():
        result[unfinished] = support_margins_by_directions(
            points[unfinished], active[unfinished], centres[unfinished]
        )
    return result


def _margins_from_edges(
    points: FloatArray,
    active: np.ndarray,
    centres: FloatArray,
    edges_from: list[np.ndarray],
    edges_to: list[np.ndarray],
) -> FloatArray:
    """Signed distances from the counter-clockwise hull edges (``-1``: no edge)."""
    m = active.shape[0]
    rows = np.arange(m)
    anywhere = active.any(axis=1)
    if not edges_from:
        return np.full(m, -np.inf)
    first = np.stack(edges_from, axis=1)  # (M, H)
    second = np.stack(edges_to, axis=1)
    valid = first >= 0
    a = points[rows[:, None], np.maximum(first, 0)]  # (M, H, 2)
    b = points[rows[:, None], np.maximum(second, 0)]
    edge = b - a
    to_centre = centres[:, None, :] - a
    length_squared = np.einsum("mhk,mhk->mh", edge, edge)
    length = np.sqrt(length_squared)
    left = (edge[..., 0] * to_centre[..., 1] - edge[..., 1] * to_centre[..., 0]) / np.where(
        length > 0, length, 1.0
    )
    along = np.clip(
        np.einsum("mhk,mhk->mh", to_centre, edge) / np.where(length_squared > 0, length_squared, 1),
        0.0,
        1.0,
    )
    nearest = to_centre - along[..., None] * edge
    segment_distance = np.hypot(nearest[..., 0], nearest[..., 1])
    has_edge = valid.any(axis=1)
    # a hull of no area (collinear points) has no inside: only the distance to it counts
    twice_area = np.where(valid, a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], 0.0).sum(axis=1)
    scale = np.where(valid, length_squared, 0.0).max(axis=1, initial=0.0)
    solid = twice_area > 1e-12 * np.maximum(scale, 1e-300)
    inside = has_edge & solid & np.all(np.where(valid, left >= 0.0, True), axis=1)
    inner = np.where(valid, left, np.inf).min(axis=1)
    outer = -np.where(valid, segment_distance, np.inf).min(axis=1)
    result: FloatArray = np.where(inside, inner, outer)
    # sets of one distinct point: minus the distance to it
    lone = anywhere & ~has_edge
    if lone.any():
        gap = points[lone] - centres[lone][:, None, :]
        result[lone] = -np.where(active[lone], np.hypot(gap[..., 0], gap[..., 1]), np.inf).min(
            axis=1
        )
    result[~anywhere] = -np.inf
    return result


def support_margins_by_directions(
    points: FloatArray, active: np.ndarray, centres: FloatArray
) -> FloatArray:
    r"""[`support_margin`][hybridkit.kinematics.support_polygon.support_margin] for
    ``M`` point sets by the support function, in ``O(P^3)``.

    The signed distance from $c$ to the boundary of $\mathrm{conv}(P)$ is $\min_u \max_i
    u \cdot (p_i - c)$ over unit directions $u$: inside, the minimum is attained at an
    edge normal; outside, at the normal of the nearest edge or the direction from the
    nearest vertex. Every pair normal and every vertex direction is therefore a
    candidate direction, and the minimum over them is exact.
    Args:
        points: ``(M, P, 2)`` contact points.
        active: ``(M, P)`` booleans, the points that belong to each set.
        centres: ``(M, 2)`` the centres of gravity.

    Returns:
        ``(M,)`` signed distances [m]; ``-inf`` for a set with no point.
    """
    relative = points - centres[:, None, :]  # (M, P, 2)
    n_points = points.shape[1]
    first, second = np.triu_indices(n_points, k=1)
    edges = points[:, second] - points[:, first]  # (M, E, 2)
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    lengths = np.linalg.norm(normals, axis=-1, keepdims=True)
    pair_ok = active[:, first] & active[:, second] & (lengths[..., 0] > 1e-15)
    normals = normals / np.where(lengths > 1e-15, lengths, 1.0)
    distances = np.linalg.norm(relative, axis=-1, keepdims=True)
    vertex_ok = active & (distances[..., 0] > 1e-15)
    outward = -relative / np.where(distances > 1e-15, distances, 1.0)  # from the vertex to c
    directions = np.concatenate([normals, -normals, outward], axis=1)  # (M, D, 2)
    usable = np.concatenate([pair_ok, pair_ok, vertex_ok], axis=1)
    projections = directions @ np.swapaxes(relative, 1, 2)  # (M, D, P)
    projections = np.where(active[:, None, :], projections, -np.inf)
    support = projections.max(axis=2)  # h(u) - u.c for each direction
    support = np.where(usable, support, np.inf)
    result: FloatArray = support.min(axis=1)
    # one distinct point (no usable direction, or only itself): minus its distance
    single = (active.sum(axis=1) == 1) | (~np.isfinite(result) & active.any(axis=1))
    if np.any(single):
        result[single] = -np.where(active[single], distances[single, :, 0], np.inf).min(axis=1)
    result[active.sum(axis=1) == 0] = -np.inf
    return result
