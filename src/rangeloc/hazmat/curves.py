"""Steps 2 and 3 of the solver: each pair's curve, trimmed by the on-edge and facing conditions.

For a non-parallel pair (i, j) the conditions "hit k lies on the line of its
wall" are linear in the position p for a fixed heading theta, so
``p(theta) = center + cos(theta) u + sin(theta) v``: an ellipse.  Both hits
lying within their edges and both rays reaching their walls from the free
side are six degree-1 conditions ``a cos + b sin + c >= 0``; each holds on
one arc of the circle of headings, whose ends are where a line meets the
unit circle.  :func:`circle_runs` intersects the arcs: the points come from a
square root, are ordered by a trig-free :func:`pseudo_angle`, the elementary
arcs between them are in or out by comparisons, and only the ends of the
runs become angles (``atan2``).  Runs lie in [0, 2 pi]; one that ends at
2 pi is joined to one that starts at 0 (its ``hi`` then exceeds 2 pi).

Parallel (or identical) walls -- the sine of the angle between them below
``tolerance.PARALLEL_SIN`` plus both edges' direction uncertainty -- fix the
heading to at most two roots of one degree-1 equation, and the position
slides along a line: segments, parametrised by metres along edge i from its
first vertex, kept where both hits lie within their edges and both rays face
their walls.
"""

from __future__ import annotations

import numpy as np

from . import _core


def pseudo_angle(c: float, s: float) -> float:
    """A trig-free stand-in for ``atan2(s, c)`` on the unit circle.

    0 at angle 0, increasing with the angle, 4 at 2 pi; its derivative
    (per radian) lies between 1/2 and 1, so pseudo lengths bound angle lengths.
    """
    return _core.pseudo_angle(c, s)


def circle_runs(coef: np.ndarray, min_piece: float) -> tuple[int, np.ndarray, np.ndarray]:
    """Runs of angles where ``a cos t + b sin t + c >= 0`` for every row (a, b, c) of ``coef``.

    Parameters
    ----------
    coef : (n, 3) float
        One degree-1 condition per row.
    min_piece : float
        Radians: elementary arcs shorter than this carry no status, runs not
        longer than it are dropped.

    Returns
    -------
    count : int
        Number of runs, or -1 if a condition holds nowhere (NaN included).
    lo, hi : (count,) float
        Radians, ``0 <= lo < 2 pi``, ``lo < hi <= lo + 2 pi``.
    """
    return _core.circle_runs(np.ascontiguousarray(coef, dtype=float), float(min_piece))


def stage1(
    i: np.ndarray,
    j: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    directions: np.ndarray,
    a: np.ndarray,
    mid: np.ndarray,
    lengths: np.ndarray,
    dir_err: np.ndarray,
    g1: np.ndarray,
    g2: np.ndarray,
    phi1: float,
    phi2: float,
    seg_min: float,
    touch: float = 0.0,
) -> tuple[np.ndarray, ...]:
    """The candidate curves of the pairs (i[r], j[r]), trimmed by the six on-edge and facing conditions.

    Parameters
    ----------
    i, j : (n,) int64
        Edge hit by beam 1 and by beam 2.
    normals, directions, a, mid : (m, 2) float
        Per edge: free-side unit normal, unit direction, first vertex and
        midpoint (metres).
    offsets, lengths, dir_err : (m,) float
        Per edge: line offset ``n . x`` and length (metres), direction
        uncertainty (sine).
    g1, g2 : (2,) float
        Body-frame hit points of the two beams, metres.
    phi1, phi2 : float
        Body-frame directions of the two beams, radians.
    seg_min : float
        Segment pieces not longer than this (metres) are dropped.
    touch : float
        Relative slack (of each condition's scale) within which conditions
        holding on ranges that touch end to end (a beam aimed exactly at a
        vertex) give a single-heading piece, ``lo == hi``: candidates the
        caller verifies.  0 keeps only those that touch exactly.

    Returns
    -------
    arc_row, arc_lo, arc_hi, arc_geo, seg_row, seg_lo, seg_hi, seg_geo
        Arcs: input row, heading range (radians) and geo (n, 6) = center, u, v
        (metres).  Segments: input row, slide range along edge i (metres) and
        geo (n, 5) = p0, tau (unit), theta (radians).
    """
    return _core.stage1(
        i, j, normals, offsets, directions, a, mid, lengths, dir_err,
        float(g1[0]), float(g1[1]), float(g2[0]), float(g2[1]), float(phi1), float(phi2), float(seg_min), float(touch),
    )  # fmt: skip
