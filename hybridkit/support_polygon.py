"""Support polygons and the signed margin of a point inside them (eqs. (10), (11)).

The support polygon :math:`P(q; c)` is the convex hull of the ground contacts of the
grounded set :math:`c`; static stability asks the centre of gravity :math:`C_G` to lie in
it. :func:`support_margin` returns the signed distance of :math:`C_G` to the polygon's
boundary [m]: positive inside, negative outside, so a guard reports how far it is from
failing. The hull comes from Qhull (``scipy.spatial.ConvexHull``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from hybridkit.validation import FloatArray


def _distance_to_segment(point: FloatArray, start: FloatArray, end: FloatArray) -> float:
    edge = end - start
    length_squared = float(edge @ edge)
    if length_squared == 0.0:
        return float(np.linalg.norm(point - start))
    s = float(np.clip((point - start) @ edge / length_squared, 0.0, 1.0))
    return float(np.linalg.norm(point - (start + s * edge)))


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
            return -min(
                _distance_to_segment(point, vertices[i], vertices[(i + 1) % len(vertices)])
                for i in range(len(vertices))
            )
    # degenerate: the hull is a segment (or a point); its extreme points along the line
    centred = contacts - contacts.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    along = centred @ direction
    start, end = contacts[np.argmin(along)], contacts[np.argmax(along)]
    return -_distance_to_segment(point, start, end)


def support_margins_batch(
    points: FloatArray, active: np.ndarray, centres: FloatArray
) -> FloatArray:
    r""":func:`support_margin` for ``M`` point sets at once, without building hulls.

    The signed distance from :math:`c` to the boundary of :math:`\mathrm{conv}(P)` is
    :math:`\min_u \max_i u \cdot (p_i - c)` over unit directions :math:`u`: inside, the
    minimum is attained at an edge normal; outside, at the normal of the nearest edge or
    the direction from the nearest vertex. Every pair normal and every vertex direction
    is therefore a candidate direction, and the minimum over them is exact.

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
