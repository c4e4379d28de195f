"""Distances between line segments, vectorised (row by row)."""

from __future__ import annotations

import numpy as np

from .trig import cross2, dot2


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b], all (n, 2)."""
    e = b - a
    ee = np.maximum(dot2(e, e), 1e-300)
    t = np.clip(dot2(p - a, e) / ee, 0.0, 1.0)
    q = a + t[:, None] * e
    return np.hypot(*(p - q).T)


def segments_intersect(a1, b1, a2, b2) -> np.ndarray:
    """Whether closed segments [a1, b1] and [a2, b2] meet (non-collinear test, touching counts)."""
    d1 = cross2(b2 - a2, a1 - a2)
    d2 = cross2(b2 - a2, b1 - a2)
    d3 = cross2(b1 - a1, a2 - a1)
    d4 = cross2(b1 - a1, b2 - a1)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~((d1 == 0) & (d2 == 0))


def segment_distance(a1, b1, a2, b2) -> np.ndarray:
    """Smallest distance between segments [a1, b1] and [a2, b2], row by row."""
    d = np.minimum.reduce(
        [
            point_segment_distance(a1, a2, b2),
            point_segment_distance(b1, a2, b2),
            point_segment_distance(a2, a1, b1),
            point_segment_distance(b2, a1, b1),
        ]
    )
    return np.where(segments_intersect(a1, b1, a2, b2), 0.0, d)


def segment_max_distance(a1, b1, a2, b2) -> np.ndarray:
    """Largest distance between points of two segments (attained at end points)."""
    return np.maximum.reduce(
        [np.hypot(*(p - q).T) for p in (a1, b1) for q in (a2, b2)]
    )
