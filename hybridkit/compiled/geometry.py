"""Geometry for the compiled flow guards, one configuration at a time.

- [`support_margin`][hybridkit.compiled.geometry.support_margin]: the signed distance of
  the centre of gravity to the support polygon (eqs. (10), (11)) by Andrew's monotone
  chain hull, with the conventions of
  [`support_margin`][hybridkit.kinematics.support_polygon.support_margin] (positive
  inside; a polygon of no area is a segment or a point, whose margin is minus the
  distance to it; no contact gives ``-inf``);
- [`segment_distance`][hybridkit.compiled.geometry.segment_distance]: the least distance
  between two segments, as
  [`segment_pair_distances`][hybridkit.kinematics.geometry.segment_pair_distances]
  computes it.
"""

from __future__ import annotations

import math

import numpy as np

from hybridkit.compiled.marker import kernel
from hybridkit.validation import BoolArray, FloatArray, IntArray


@kernel(allocates=False)
def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ex, ey = bx - ax, by - ay
    length = ex * ex + ey * ey
    along = 0.0
    if length > 0.0:
        along = min(max(((px - ax) * ex + (py - ay) * ey) / length, 0.0), 1.0)
    dx, dy = px - (ax + along * ex), py - (ay + along * ey)
    return math.sqrt(dx * dx + dy * dy)


@kernel(allocates=False)
def support_margin(
    points: FloatArray, active: BoolArray, cx: float, cy: float, order: IntArray, hull: IntArray
) -> float:
    """Signed distance of ``(cx, cy)`` to the hull of ``points[i]`` where ``active[i]``.

    ``order`` and ``hull`` are integer scratch arrays of ``2 P + 1`` entries.
    """
    count = 0
    for i in range(points.shape[0]):
        if active[i]:
            order[count] = i
            count += 1
    if count == 0:
        return -np.inf
    for i in range(1, count):  # insertion sort by (x, y): P is small
        item = order[i]
        x, y = points[item, 0], points[item, 1]
        j = i - 1
        while j >= 0:
            previous = order[j]
            px = points[previous, 0]
            if not (px > x or (px == x and points[previous, 1] > y)):
                break
            order[j + 1] = previous
            j -= 1
        order[j + 1] = item
    # the monotone chain, lower hull then upper, in one loop: each point drops the hull's
    # last vertices while they do not turn left towards it (the upper hull keeps the
    # lower one); written out, not called per point: 3.7x faster at 18 points
    size = 0
    floor = 2
    for k in range(2 * count - 1):
        if k == count:
            floor = size + 1
        p = order[k] if k < count else order[2 * count - 2 - k]
        x, y = points[p, 0], points[p, 1]
        while size >= floor:
            a, b = hull[size - 2], hull[size - 1]
            ax, ay = points[a, 0], points[a, 1]
            if (points[b, 0] - ax) * (y - ay) - (points[b, 1] - ay) * (x - ax) > 0.0:
                break
            size -= 1
        hull[size] = p
        size += 1
    vertices = max(size - 1, 1)  # the last vertex repeats the first
    if vertices == 1:
        dx, dy = points[hull[0], 0] - cx, points[hull[0], 1] - cy
        return -math.sqrt(dx * dx + dy * dy)
    twice_area = 0.0
    scale = 0.0
    inner = np.inf
    inside = True
    for e in range(vertices):
        a, b = hull[e], hull[e + 1]
        ax, ay, bx, by = points[a, 0], points[a, 1], points[b, 0], points[b, 1]
        twice_area += ax * by - ay * bx
        ex, ey = bx - ax, by - ay
        length_squared = ex * ex + ey * ey
        scale = max(scale, length_squared)
        length = math.sqrt(length_squared)
        left = (ex * (cy - ay) - ey * (cx - ax)) / (length if length > 0.0 else 1.0)
        if left < 0.0:
            inside = False
        inner = min(inner, left)
    if inside and twice_area > 1e-12 * max(scale, 1e-300):
        return inner
    outer = np.inf  # outside, or a polygon of no area: minus the distance to its edges
    for e in range(vertices):
        a, b = hull[e], hull[e + 1]
        ax, ay, bx, by = points[a, 0], points[a, 1], points[b, 0], points[b, 1]
        outer = min(outer, _point_segment(cx, cy, ax, ay, bx, by))
    return -outer


@kernel(allocates=False)
def _point_to_segment(
    point: FloatArray, start: FloatArray, edge: FloatArray, length_squared: float
) -> float:
    dimension = point.shape[0]
    dot = 0.0
    for k in range(dimension):
        dot += (point[k] - start[k]) * edge[k]
    along = min(max(dot / length_squared, 0.0), 1.0)
    total = 0.0
    for k in range(dimension):
        gap = point[k] - (start[k] + along * edge[k])
        total += gap * gap
    return math.sqrt(total)


@kernel(allocates=False)
def segment_distance(
    a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray, d1: FloatArray, d2: FloatArray
) -> float:
    """Least distance between segments ``a0 -> a1`` and ``b0 -> b1`` (``d1``, ``d2`` are
    scratch vectors of the dimension): Ericson's clamped closest points, and the four
    end-to-segment distances for (nearly) parallel segments."""
    dimension = a0.shape[0]
    a = e = f = c = b = 0.0
    for k in range(dimension):
        d1[k] = a1[k] - a0[k]
        d2[k] = b1[k] - b0[k]
        r = a0[k] - b0[k]
        a += d1[k] * d1[k]
        e += d2[k] * d2[k]
        f += d2[k] * r
        c += d1[k] * r
        b += d1[k] * d2[k]
    tiny = 1e-300
    a_point, e_point = a <= tiny, e <= tiny
    safe_a = 1.0 if a_point else a
    safe_e = 1.0 if e_point else e
    denominator = a * e - b * b
    s = 0.0
    if denominator > 1e-12 * max(a * e, tiny):
        s = min(max((b * f - c * e) / (denominator if denominator > 0 else 1.0), 0.0), 1.0)
    t = (b * s + f) / safe_e
    if t < 0.0:
        s = min(max(-c / safe_a, 0.0), 1.0)
    elif t > 1.0:
        s = min(max((b - c) / safe_a, 0.0), 1.0)
    t = min(max(t, 0.0), 1.0)
    if a_point:
        t = min(max(f / safe_e, 0.0), 1.0)
        s = 0.0
    if e_point:
        if not a_point:
            s = min(max(-c / safe_a, 0.0), 1.0)
        t = 0.0
    total = 0.0
    for k in range(dimension):
        gap = (a0[k] + s * d1[k]) - (b0[k] + t * d2[k])
        total += gap * gap
    closest = math.sqrt(total)
    closest = min(closest, _point_to_segment(a0, b0, d2, safe_e))
    closest = min(closest, _point_to_segment(a1, b0, d2, safe_e))
    closest = min(closest, _point_to_segment(b0, a0, d1, safe_a))
    return min(closest, _point_to_segment(b1, a0, d1, safe_a))


@kernel(allocates=False)
def _body_core(
    ends: FloatArray, n_bodies: int, body: int, radius: float, box: bool, out: FloatArray
) -> None:
    """Body ``body``'s core into ``out`` ``(4, 2)``, as
    [`pair_clearances`][hybridkit.guards.self_collision.pair_clearances] builds it: a
    box's corners, a capsule's segment (each end twice)."""
    sx, sy = ends[body, 0], ends[body, 1]
    ex, ey = ends[n_bodies + body, 0], ends[n_bodies + body, 1]
    if not box:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = sx, sy, ex, ey
        out[2, 0], out[2, 1], out[3, 0], out[3, 1] = ex, ey, sx, sy
        return
    dx, dy = ex - sx, ey - sy
    length = math.sqrt(dx * dx + dy * dy)
    scale = radius / length if length > 0.0 else 0.0
    px, py = -dy * scale, dx * scale
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = sx - px, sy - py, ex - px, ey - py
    out[2, 0], out[2, 1], out[3, 0], out[3, 1] = ex + px, ey + py, sx + px, sy + py


@kernel(allocates=False)
def _vertex_edge_distance(points: FloatArray, polygon: FloatArray) -> float:
    least = np.inf
    k = polygon.shape[0]
    for p in range(points.shape[0]):
        for e in range(k):
            f = (e + 1) % k
            least = min(
                least,
                _point_segment(
                    points[p, 0],
                    points[p, 1],
                    polygon[e, 0],
                    polygon[e, 1],
                    polygon[f, 0],
                    polygon[f, 1],
                ),
            )
    return least


@kernel(allocates=False)
def _axis_separation(polygon: FloatArray, other: FloatArray) -> float:
    best = -np.inf
    k = polygon.shape[0]
    for e in range(k):
        f = (e + 1) % k
        nx, ny = -(polygon[f, 1] - polygon[e, 1]), polygon[f, 0] - polygon[e, 0]
        length = math.sqrt(nx * nx + ny * ny)
        if not length > 1e-15:
            continue
        nx, ny = nx / length, ny / length
        own_low, own_high, low, high = np.inf, -np.inf, np.inf, -np.inf
        for p in range(k):
            value = polygon[p, 0] * nx + polygon[p, 1] * ny
            own_low, own_high = min(own_low, value), max(own_high, value)
        for p in range(other.shape[0]):
            value = other[p, 0] * nx + other[p, 1] * ny
            low, high = min(low, value), max(high, value)
        best = max(best, max(low - own_high, own_low - high))
    return best


@kernel(allocates=False)
def convex_clearance(first: FloatArray, second: FloatArray) -> float:
    """[`convex_clearances`][hybridkit.kinematics.geometry.convex_clearances] of two
    polygons ``(k, 2)``."""
    distance = min(_vertex_edge_distance(first, second), _vertex_edge_distance(second, first))
    separation = max(_axis_separation(first, second), _axis_separation(second, first))
    return distance if separation > 0.0 else min(separation, 0.0)


@kernel(allocates=False)
def body_pair_clearance(
    ends: FloatArray,
    n_bodies: int,
    i: int,
    j: int,
    radius_i: float,
    radius_j: float,
    box_i: bool,
    box_j: bool,
    cores: FloatArray,
) -> float:
    """Surface clearance of bodies ``i`` and ``j`` when one is a box (``cores`` is a
    ``(2, 4, 2)`` scratch array)."""
    _body_core(ends, n_bodies, i, radius_i, box_i, cores[0])
    _body_core(ends, n_bodies, j, radius_j, box_j, cores[1])
    gap = convex_clearance(cores[0], cores[1])
    return gap - (0.0 if box_i else radius_i) - (0.0 if box_j else radius_j)
