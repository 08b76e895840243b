"""Planar distances shared by guards, costs and examples: point to segments.

Used by the support polygon margins of eqs. (10), (11) (distance to a hull edge) and by
examples that measure clearance between a point and link bodies.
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
