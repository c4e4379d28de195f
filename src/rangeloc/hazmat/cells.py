"""Bounded-noise cells: heading slices and convex polygons that hold every feasible pose.

Step of the bounded-noise solver (:func:`rangeloc.solver.locate` with
``noise``): for each candidate edge pair (i, j) of the base beams, the
compiled kernel ``_core.noise_cells`` returns *cells* -- a heading slice
[a, b] and a convex polygon of positions -- whose union holds every pose
(p, theta) with hits on i and j whose true readings lie within the bounds.

Construction (every step enlarges, none shrinks):

1. *Hit sets.*  Beam k's hit point in the body frame, ``s_k + t u(phi_k +
   delta)`` with t in [lo_k, hi_k] and |delta| <= angle (beams 2..K), lies
   in a convex polygon G_k (:func:`hit_sets`: a segment, or the annular
   sector's hull by tangent lines).
2. *Headings.*  Each of the six on-edge and facing conditions is degree 1 in
   theta for fixed hit points and affine in them; shifted by its largest
   change over G, each holds on one arc of headings, and slices are cut from
   the intersection of the arcs (at most ``max_span`` wide).
3. *Sweep.*  At a fixed heading the positions form a parallelogram P(theta)
   (both "hit on the wall's line" conditions are linear in p and in the hit
   points); over a slice the sweep lies in conv(P(a) u P(b)) grown by the
   chord error eps = (b - a)^2 / 8 * max |p''|.  For fixed hit points the
   position is p = pc - w1 f1 - w2 f2 with f_k = n_k . R(theta) g_k, sinusoids
   in theta, so p'' = w1 f1 + w2 f2 and |p''| <= |w1| max|f1| + |w2| max|f2|,
   the maxima taken exactly over the slice and the vertices of G (at most
   |w1| max|g1| + |w2| max|g2|; far less where a beam meets its wall
   obliquely).  Each cell is then grown by eps as the intersection of the
   half-planes tangent to the polygon plus a disk of radius eps, in turns of
   at most pi / 4 at each vertex (convex.hpp ``grown``).  Nearly parallel
   walls (|n_i x n_j| < 1e-3), whose parallelogram frame is ill-conditioned,
   use instead each beam's rectangle in its wall's frame: a hit R(theta) g on
   the wall's line puts n . p in n . a - {n . R(theta) g}, within the edge puts
   t . p in [t . a, t . a + length] - {t . R(theta) g}, both ranges exact over
   the slice and G; the cell is one beam's rectangle clipped by the other's.
   The further beams of K >= 3 rigs use the positions from which the beam can
   hit the edge at a distance in [lo, hi] over the slice: the edge plus the
   annular sector of directions, enclosed by a convex polygon.
4. *Trim.*  Each cell is clipped to the strips that hold every hit within its
   edge over the slice (exact ranges of the sinusoids over the slice and over
   the vertices of G).  A pose is infeasible where beam k meets non-free
   space strictly before lo_k.  For each convex piece Q of non-free space
   near the swept rays (:mod:`rangeloc.obstacles`), the positions whose rays
   meet Q before lo_k in both end directions of the slice, (Q - lo u(a)) n
   (Q - lo u(b)) (Minkowski sums with the reversed segments), meet it in
   every direction between (the meeting points and the segment joining them
   lie in Q); eroded by the rounding margin (and by the path of an offset
   origin), that convex region is subtracted from the cell (the rest splits
   into convex pieces), and a cell inside one is dropped.  The piece of the wall a
   beam hits is not tested for that beam (it can only trim the cell's own
   slack; leaving out a test only enlarges the cell).
5. *Refine.*  Slices are halved until the chord error is below ``kappa`` of
   the cell's transverse width, and (``block_depth`` more times) where an edge
   blocks part of a cell; a child cell is intersected with its parent's.  A
   slice where a region ends (the on-edge strips cut its cell) is emitted in
   sub-slices, each with its own sweep and strips, intersected with what the
   slice's blocking left: enough that the strips' ends move over each by at
   most ``kappa`` of the cell's length along the edge, at most
   2^(block_depth - depth) (and more where the chord error asks).  Past
   ``budget`` slices no slice is halved any more: the answer stays sound,
   only coarser (``coarse`` in the result).

Every emitted polygon is grown by the rounding margin.  Coordinates are
computed relative to a vertex of edge i (maps far from the origin keep their
precision).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _core

#: Vertices per beam hit-set polygon the kernel accepts.
MAX_G = 12


@dataclass(frozen=True)
class BeamBounds:
    """Per beam (K rows): body-frame origin (m), nominal direction (rad), true
    distance bounds [lo, hi] (m), direction error bound (rad), nominal hit
    point (m)."""

    s: np.ndarray
    phi: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    angle: np.ndarray
    gbar: np.ndarray

    def __len__(self) -> int:
        return len(self.phi)


def hit_sets(beams: BeamBounds) -> tuple[np.ndarray, np.ndarray]:
    """Convex polygons holding each beam's possible body-frame hit points.

    Beam k's hit point is ``s_k + t u(phi_k + delta)``, t in [lo_k, hi_k],
    |delta| <= angle_k: a segment without angle error, else an annular
    sector, enclosed by its inner chord and the tangents to its outer arc at
    m + 1 equally spaced directions (the arc between two tangent points lies
    inside the two tangents).

    Returns (G (K, 2 * MAX_G) vertex coordinates, flattened; nG (K,) vertex counts).
    """
    K = len(beams)
    G = np.zeros((K, 2 * MAX_G))
    nG = np.zeros(K, dtype=np.int64)
    for k in range(K):
        s, phi, lo, hi, a = beams.s[k], float(beams.phi[k]), float(beams.lo[k]), float(beams.hi[k]), float(beams.angle[k])
        if a <= 0.0:
            pts = [s + lo * np.array([math.cos(phi), math.sin(phi)]), s + hi * np.array([math.cos(phi), math.sin(phi)])]
        else:
            m = int(min(MAX_G - 4, max(1, math.ceil(2 * a / 0.2))))
            w = 2 * a / m
            ends = [phi - a + q * w for q in range(m + 1)]
            pts = [s + lo * np.array([math.cos(ends[0]), math.sin(ends[0])])]
            pts.append(s + hi * np.array([math.cos(ends[0]), math.sin(ends[0])]))
            for q in range(m):
                mid = ends[q] + 0.5 * w
                pts.append(s + hi / math.cos(0.5 * w) * np.array([math.cos(mid), math.sin(mid)]))
            pts.append(s + hi * np.array([math.cos(ends[-1]), math.sin(ends[-1])]))
            pts.append(s + lo * np.array([math.cos(ends[-1]), math.sin(ends[-1])]))
        arr = np.asarray(pts, dtype=float)
        nG[k] = len(arr)
        G[k, : 2 * len(arr)] = arr.ravel()
    return G, nG


def noise_cells(
    i: np.ndarray,
    j: np.ndarray,
    ws,
    grid,
    pieces,
    beams: BeamBounds,
    k1: int,
    k2: int,
    *,
    kappa: float,
    max_span: float,
    min_span: float,
    block_depth: int,
    margin: float,
    budget: int,
) -> dict:
    """The cells of the edge pairs (i, j) (see the module docstring).

    ``pieces``: the convex pieces of non-free space (:func:`rangeloc.obstacles.convex_pieces`).

    Returns a dict of arrays: ``row`` (index into i, j), ``edges`` (n, K) (the
    edge hit by each beam, -1 where not fixed), ``lo``/``hi`` (the slice,
    rad; ``lo`` in [0, 2 pi), ``hi`` may exceed 2 pi), ``start`` (n + 1,
    offsets of each cell's vertices in ``xy``), ``xy`` (vertices, counter-
    clockwise, m); and the counters ``slices``, ``killed``, ``empty`` and the
    flag ``coarse`` (the budget stopped refinement).
    """
    G, nG = hit_sets(beams)
    return _core.noise_cells(
        np.ascontiguousarray(i, dtype=np.int64), np.ascontiguousarray(j, dtype=np.int64),
        ws.a, ws.b, ws.normals, ws.directions, ws.lengths, grid, pieces.start, pieces.xy, pieces.grid, pieces.edge_piece,
        np.ascontiguousarray(beams.s, dtype=float), np.ascontiguousarray(beams.phi, dtype=float),
        np.ascontiguousarray(beams.lo, dtype=float), np.ascontiguousarray(beams.hi, dtype=float),
        np.ascontiguousarray(beams.angle, dtype=float), np.ascontiguousarray(beams.gbar, dtype=float),
        G, nG, int(k1), int(k2), float(kappa), float(max_span), float(min_span), int(block_depth), float(margin), int(budget),
    )


def erode(K: np.ndarray, H: np.ndarray) -> np.ndarray:
    """The convex polygon K (counter-clockwise, (n, 2), m) eroded by the convex polygon H ((m, 2), m).

    The points x with x + h in K for every h in H, as the blocked regions of
    beams with an offset origin use it (``convex.hpp`` ``erode``: K's
    half-planes moved inward by H's support); an empty (0, 2) array when
    nothing is left.
    """
    return _core.convex_erode(np.ascontiguousarray(K, dtype=float), np.ascontiguousarray(H, dtype=float))


def grown(P: np.ndarray, r: float) -> np.ndarray:
    """A convex polygon holding P + disk(r), P convex and counter-clockwise ((n, 2), m; r in m).

    The cells' growth by their chord error and by the rounding margin
    (``convex.hpp`` ``grown``): tangent half-planes of P + disk(r), at most two
    per vertex, so every vertex of the result lies within r / cos(pi / 4) of P
    and there are at most n + 3 of them.
    """
    return _core.convex_grown(np.ascontiguousarray(P, dtype=float), float(r))


def sweeps_meet(Q: np.ndarray, da, db) -> np.ndarray:
    """(Q + [0, da]) intersected with (Q + [0, db]), Q convex and counter-clockwise ((n, 2), m).

    The blocked regions' core (``convex.hpp`` ``sweeps_meet``: the first sweep
    clipped by the half-planes of the second that are tighter); an empty
    (0, 2) array when nothing is left.
    """
    return _core.convex_sweeps_meet(np.ascontiguousarray(Q, dtype=float), float(da[0]), float(da[1]), float(db[0]), float(db[1]))


def sum_meets(A: np.ndarray, B: np.ndarray, Q: np.ndarray, margin: float = 0.0, C: np.ndarray | None = None) -> bool:
    """Whether the Minkowski sum A + B (+ C) meets Q within ``margin`` (all convex, counter-clockwise, (n, 2), m).

    The blocking tests' filter (``convex.hpp`` ``sum_meets``): the separating-axis
    test on the edge normals of the terms and of Q, each at the sum's support,
    without building the sum.
    """
    C = np.zeros((0, 2)) if C is None else C
    A, B, C, Q = (np.ascontiguousarray(X, dtype=float).reshape(-1, 2) for X in (A, B, C, Q))
    return bool(_core.convex_sum_meets(A, B, C, Q, float(margin)))


def reaches_all(Q: np.ndarray, C: np.ndarray, H: np.ndarray, ra, rb, margin: float = 0.0) -> bool:
    """Whether every segment [o, o + ra] and [o, o + rb], o a vertex of C + H, meets Q shrunk by ``margin``.

    The whole-cell kill test (``convex.hpp`` ``reaches_all``): o runs over each
    vertex of C moved by each vertex of H (H empty: C's vertices); Q convex and
    counter-clockwise, its half-planes moved inward by the margin (m).
    """
    Q, C, H = (np.ascontiguousarray(X, dtype=float).reshape(-1, 2) for X in (Q, C, H))
    return bool(_core.convex_reaches_all(Q, C, H, float(ra[0]), float(ra[1]), float(rb[0]), float(rb[1]), float(margin)))
