"""Distances shared by guards, costs and examples: point to segments, segment to segment.

Used by the support polygon margins of eqs. (10), (11) (distance to a hull edge), by the
self-collision guard and the obstacle clearance cost (capsule bodies), and by examples
that measure clearance between a point and link bodies.
"""

from __future__ import annotations

import numpy as np

from hybridkit.validation import FloatArray


def segment_distances(point: FloatArray, starts: FloatArray, ends: FloatArray) -> FloatArray:
    """Distance [m] from ``point`` ``(2,)`` to each segment ``starts[i] -> ends[i]`` ``(k, 2)``.

    A segment whose ends coincide is a point: the distance to it.
    """
    edges = ends - starts
    lengths = np.einsum("ij,ij->i", edges, edges)
    along = np.clip(
        np.einsum("ij,ij->i", point - starts, edges) / np.where(lengths > 0, lengths, 1.0),
        0.0,
        1.0,
    )
    nearest = starts + along[:, None] * edges
    result: FloatArray = np.linalg.norm(point - nearest, axis=1)
    return result


def segment_pair_distances(
    starts_a: FloatArray, ends_a: FloatArray, starts_b: FloatArray, ends_b: FloatArray
) -> FloatArray:
    """Least distance [m] between segments ``a[i]`` and ``b[i]``, in any dimension.

    Every argument has shape ``(..., k, dimension)``; the result ``(..., k)``. A segment
    whose ends coincide is a point. The closest points are the clamped minimiser of
    ``|a(s) - b(t)|^2`` over ``s, t in [0, 1]`` (Ericson, *Real-Time Collision
    Detection*, section 5.1.9), or for (nearly) parallel segments the nearest of their
    ends to the other segment; crossing segments are at distance 0.
    """
    d1, d2 = ends_a - starts_a, ends_b - starts_b
    r = starts_a - starts_b
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    tiny = 1e-300
    a_point, e_point = a <= tiny, e <= tiny
    safe_a, safe_e = np.where(a_point, 1.0, a), np.where(e_point, 1.0, e)
    denominator = a * e - b * b
    # s on the line of a closest to the line of b (0 for parallel lines), clamped
    s = np.where(
        denominator > 1e-12 * np.maximum(a * e, tiny),
        np.clip((b * f - c * e) / np.where(denominator > 0, denominator, 1.0), 0.0, 1.0),
        0.0,
    )
    t = (b * s + f) / safe_e
    # t outside [0, 1]: clamp it and recompute s for that end of b
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0), s)
    s = np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments: a point against a segment, or two points
    t = np.where(a_point, np.clip(f / safe_e, 0.0, 1.0), t)
    s = np.where(a_point, 0.0, s)
    s = np.where(e_point & ~a_point, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(e_point, 0.0, t)
    gap = (starts_a + s[..., None] * d1) - (starts_b + t[..., None] * d2)
    closest = np.sqrt(np.einsum("...i,...i->...", gap, gap))
    # (near-)parallel lines: the minimum may sit at any end, so take the ends too
    ends = [
        _point_segment(starts_a, starts_b, d2, safe_e),
        _point_segment(ends_a, starts_b, d2, safe_e),
        _point_segment(starts_b, starts_a, d1, safe_a),
        _point_segment(ends_b, starts_a, d1, safe_a),
    ]
    result: FloatArray = np.minimum(closest, np.minimum.reduce(ends))
    return result


def _point_segment(
    point: FloatArray, start: FloatArray, edge: FloatArray, length_squared: FloatArray
) -> FloatArray:
    along = np.clip(np.einsum("...i,...i->...", point - start, edge) / length_squared, 0.0, 1.0)
    gap = point - (start + along[..., None] * edge)
    result: FloatArray = np.sqrt(np.einsum("...i,...i->...", gap, gap))
    return result


def box_corners(
    starts: FloatArray, ends: FloatArray, half_widths: FloatArray | float
) -> FloatArray:
    """The corners ``(..., 4, 2)``, in order around, of planar boxes: the segment
    ``start -> end`` (the box's length) widened by ``half_width`` on each side, with flat
    ends (a capsule has round ones). ``starts``, ``ends`` are ``(..., 2)``, ``half_widths``
    broadcasts against ``(...)``."""
    edge = ends - starts
    length = np.sqrt(np.einsum("...i,...i->...", edge, edge))
    along = edge / np.where(length > 0, length, 1.0)[..., None]
    side = np.stack([-along[..., 1], along[..., 0]], axis=-1) * np.asarray(half_widths)[..., None]
    result: FloatArray = np.stack([starts - side, ends - side, ends + side, starts + side], axis=-2)
    return result


def convex_clearances(first: FloatArray, second: FloatArray) -> FloatArray:
    """Signed clearance [m] between planar convex polygons (vertices in order around,
    ``(..., k, 2)``; a segment is two vertices, a point one vertex repeated).

    Positive: their distance (the least vertex-to-edge distance, exact for disjoint
    convex polygons). Negative or zero: they overlap, by the least translation that
    separates them (the separating-axis theorem's smallest overlap). The result is
    ``(...)``.
    """
    distance = np.minimum(
        _vertex_edge_distances(first, second), _vertex_edge_distances(second, first)
    )
    separation = np.maximum(_axis_separation(first, second), _axis_separation(second, first))
    result: FloatArray = np.where(separation > 0.0, distance, np.minimum(separation, 0.0))
    return result


def _vertex_edge_distances(points: FloatArray, polygon: FloatArray) -> FloatArray:
    """Least distance from any vertex of ``points`` to any edge of ``polygon``."""
    starts = polygon
    edges = np.roll(polygon, -1, axis=-2) - polygon  # (..., k, 2)
    lengths = np.einsum("...i,...i->...", edges, edges)
    safe = np.where(lengths > 0, lengths, 1.0)
    offsets = points[..., :, None, :] - starts[..., None, :, :]  # (..., p, k, 2)
    along = np.clip(np.einsum("...pki,...ki->...pk", offsets, edges) / safe[..., None, :], 0, 1)
    gaps = offsets - along[..., None] * edges[..., None, :, :]
    result: FloatArray = np.sqrt(np.einsum("...i,...i->...", gaps, gaps)).min(axis=(-2, -1))
    return result


def _axis_separation(polygon: FloatArray, other: FloatArray) -> FloatArray:
    """The largest gap between the shadows of the two shapes on ``polygon``'s edge
    normals (negative where every shadow overlaps); ``-inf`` for a point."""
    edges = np.roll(polygon, -1, axis=-2) - polygon
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    lengths = np.sqrt(np.einsum("...i,...i->...", normals, normals))
    valid = lengths > 1e-15
    normals = normals / np.where(valid, lengths, 1.0)[..., None]
    own = np.einsum("...pi,...ki->...kp", polygon, normals)  # (..., k axes, p points)
    theirs = np.einsum("...pi,...ki->...kp", other, normals)
    gaps = np.maximum(
        theirs.min(axis=-1) - own.max(axis=-1), own.min(axis=-1) - theirs.max(axis=-1)
    )
    result: FloatArray = np.where(valid, gaps, -np.inf).max(axis=-1)
    return result
