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
