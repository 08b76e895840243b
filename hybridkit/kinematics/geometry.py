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
    a, e, f, c, b = _dot(d1, d1), _dot(d2, d2), _dot(d2, r), _dot(d1, r), _dot(d1, d2)
    tiny = 1e-300
    a_point, e_point = a <= tiny, e <= tiny
    safe_a, safe_e = np.where(a_point, 1.0, a), np.where(e_point, 1.0, e)
    denominator = a * e - b * b
    # s on the line of a closest to the line of b (0 for parallel lines), clamped
    s = np.where(
        denominator > 1e-12 * np.maximum(a * e, tiny),
        _unit_clip((b * f - c * e) / np.where(denominator > 0, denominator, 1.0)),
        0.0,
    )
    t: FloatArray = (b * s + f) / safe_e
    # t outside [0, 1]: clamp it and recompute s for that end of b
    s = np.where(t < 0.0, _unit_clip(-c / safe_a), s)
    s = np.where(t > 1.0, _unit_clip((b - c) / safe_a), s)
    t = _unit_clip(t)
    # degenerate segments: a point against a segment, or two points
    t = np.where(a_point, _unit_clip(f / safe_e), t)
    s = np.where(a_point, 0.0, s)
    s = np.where(e_point & ~a_point, _unit_clip(-c / safe_a), s)
    t = np.where(e_point, 0.0, t)
    gap = (starts_a + s[..., None] * d1) - (starts_b + t[..., None] * d2)
    closest = np.sqrt(_dot(gap, gap))
    # (near-)parallel lines: the minimum may sit at any end, so take the ends too (each
    # end against the other segment, in one pass)
    ends = _point_segment(
        np.stack([starts_a, ends_a, starts_b, ends_b]),
        np.stack([starts_b, starts_b, starts_a, starts_a]),
        np.stack([d2, d2, d1, d1]),
        np.stack([safe_e, safe_e, safe_a, safe_a]),
    )
    result: FloatArray = np.minimum(closest, ends.min(axis=0))
    return result


def _dot(x: FloatArray, y: FloatArray) -> FloatArray:
    """Dot products over the last axis (``np.vecdot`` where numpy has it, >= 2.0)."""
    if _VECDOT is not None:
        return _VECDOT(x, y)  # type: ignore[no-any-return]
    result: FloatArray = np.einsum("...i,...i->...", x, y)
    return result


_VECDOT = getattr(np, "vecdot", None)


def _unit_clip(x: FloatArray) -> FloatArray:
    """``x`` clamped to [0, 1] (NaN stays NaN, as with ``np.clip``)."""
    result: FloatArray = np.minimum(np.maximum(x, 0.0), 1.0)
    return result


def _point_segment(
    point: FloatArray, start: FloatArray, edge: FloatArray, length_squared: FloatArray
) -> FloatArray:
    along = _unit_clip(_dot(point - start, edge) / length_squared)
    gap = point - (start + along[..., None] * edge)
    result: FloatArray = np.sqrt(_dot(gap, gap))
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
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    batch = np.broadcast_shapes(first.shape[:-2], second.shape[:-2])
    first = np.broadcast_to(first, (*batch, *first.shape[-2:]))
    second = np.broadcast_to(second, (*batch, *second.shape[-2:]))
    # vertices and coordinates first, so that every reduction runs over leading axes
    a = np.ascontiguousarray(np.moveaxis(first, (-2, -1), (0, 1)))
    b = np.ascontiguousarray(np.moveaxis(second, (-2, -1), (0, 1)))
    if a.shape[0] == b.shape[0]:  # both directions in one pass: (k, 2, 2, ...)
        both = np.stack([a, b], axis=2)
        swapped = np.stack([b, a], axis=2)
        distance = _vertex_edge_distances(swapped, both).min(axis=0)
        separation = _axis_separation(both, swapped).max(axis=0)
    else:
        distance = np.minimum(_vertex_edge_distances(a, b), _vertex_edge_distances(b, a))
        separation = np.maximum(_axis_separation(a, b), _axis_separation(b, a))
    result: FloatArray = np.where(separation > 0.0, distance, np.minimum(separation, 0.0))
    return result


def _edges(polygon: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each edge's x and y ``(k, ...)``, from vertex ``i`` to vertex ``i + 1`` (the last
    to the first), of a polygon ``(k, 2, ...)``."""
    following = polygon[[*range(1, polygon.shape[0]), 0]]
    return following[:, 0] - polygon[:, 0], following[:, 1] - polygon[:, 1]


def _vertex_edge_distances(points: FloatArray, polygon: FloatArray) -> FloatArray:
    """Least distance from any vertex of ``points`` ``(p, 2, ...)`` to any edge of
    ``polygon`` ``(k, 2, ...)``."""
    edge_x, edge_y = _edges(polygon)  # (k, ...)
    lengths = edge_x * edge_x + edge_y * edge_y
    safe = np.where(lengths > 0, lengths, 1.0)
    offset_x = points[:, None, 0] - polygon[None, :, 0]  # (p, k, ...)
    offset_y = points[:, None, 1] - polygon[None, :, 1]
    along = _unit_clip((offset_x * edge_x + offset_y * edge_y) / safe)
    gap_x = offset_x - along * edge_x
    gap_y = offset_y - along * edge_y
    squared = gap_x * gap_x + gap_y * gap_y
    result: FloatArray = np.sqrt(squared.min(axis=(0, 1)))
    return result


def _axis_separation(polygon: FloatArray, other: FloatArray) -> FloatArray:
    """The largest gap between the shadows of the two shapes on ``polygon``'s edge
    normals (negative where every shadow overlaps); ``-inf`` for a point. Both are
    ``(vertices, 2, ...)``."""
    edge_x, edge_y = _edges(polygon)
    lengths = np.sqrt(edge_x * edge_x + edge_y * edge_y)
    valid = lengths > 1e-15
    safe = np.where(valid, lengths, 1.0)
    normal_x, normal_y = -edge_y / safe, edge_x / safe  # (k, ...)
    own = polygon[:, None, 0] * normal_x + polygon[:, None, 1] * normal_y  # (p, k, ...)
    theirs = other[:, None, 0] * normal_x + other[:, None, 1] * normal_y
    gaps = np.maximum(theirs.min(axis=0) - own.max(axis=0), own.min(axis=0) - theirs.max(axis=0))
    result: FloatArray = np.where(valid, gaps, -np.inf).max(axis=0)
    return result
