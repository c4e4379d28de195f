"""Ray casting against wall segments: the first wall along each ray.

A ray stops at its first boundary point: touching an edge's end point
(a vertex) counts as a hit.  :func:`first_hits` casts every ray at every edge
(vectorised numpy: :func:`rangeloc.simulate` and the references of the
tests); :func:`ray_first_hits` (compiled, ``raycast.cpp``) looks only at the
edges listed in the grid cells along each ray, which is how the solver
verifies the candidate poses of three or more readings.
:func:`hit_path_edges` finds, for that search, the edges near the path a
beam's hit point sweeps over each candidate piece.
"""

from __future__ import annotations

import numpy as np

from .. import tolerance as tol
from . import _core
from .grid import EdgeGrid
from .trig import cross2


def first_hits(
    origins: np.ndarray, directions: np.ndarray, a: np.ndarray, b: np.ndarray, chunk: int = 4096
) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the first wall along each ray, and the edge hit.

    Parameters
    ----------
    origins, directions : (n, 2)
        Ray origins (metres) and unit directions.
    a, b : (m, 2)
        Edge end points (metres).

    Returns
    -------
    distance : (n,) float, ``inf`` where no edge is hit.
    edge : (n,) int, index of the edge hit first (-1 where none).  When the
        ray hits a vertex shared by two edges, the lower index is reported.
    """
    origins = np.atleast_2d(np.asarray(origins, dtype=float))
    directions = np.atleast_2d(np.asarray(directions, dtype=float))
    n = len(origins)
    dist = np.full(n, np.inf)
    edge = np.full(n, -1, dtype=np.int64)
    e = b - a
    # Rows per block so that a block holds about `chunk * 256` ray-edge pairs.
    step = max(1, chunk * 256 // max(1, len(a)))
    for s in range(0, n, step):
        o = origins[s : s + step][:, None, :]
        d = directions[s : s + step][:, None, :]
        denom = cross2(d, e[None])
        w = a[None] - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t = cross2(w, e[None]) / denom
            u = cross2(w, d) / denom
        slack = tol.RAY_PARAM
        length = np.abs(e).sum(-1)[None]
        # Walls parallel to the ray (within tol.COLLINEAR) are hit only if on its line, at their
        # nearer end ahead (at 0 if the origin is on them): the crossing formula would divide
        # rounding by rounding there.
        par = np.abs(denom) <= tol.COLLINEAR * length
        hit = ~par & (t > 0) & (u >= -slack) & (u <= 1 + slack)
        coll = par & (np.abs(cross2(w, d)) <= tol.COLLINEAR * (np.abs(w).sum(-1) + length))
        if coll.any():
            ta = np.einsum("ijk,ijk->ij", w, np.broadcast_to(d, w.shape))
            tb = np.einsum("ijk,ijk->ij", (b[None] - o), np.broadcast_to(d, w.shape))
            near = np.where((ta > 0) == (tb > 0), np.minimum(ta, tb), 0.0)
            coll &= near >= 0
            t = np.where(coll, near, t)
            hit = hit | coll
        t = np.where(hit, t, np.inf)
        k = np.argmin(t, axis=1)
        dist[s : s + step] = t[np.arange(len(k)), k]
        edge[s : s + step] = np.where(np.isfinite(dist[s : s + step]), k, -1)
    return dist, edge


def ray_first_hits(
    o: np.ndarray, d: np.ndarray, reach: np.ndarray, pad: float, ray_param: float, a: np.ndarray, b: np.ndarray, grid: EdgeGrid
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest wall along each ray up to its reach, from the grid cells along the ray.

    A wall is hit at distance t > 0 where the ray's line crosses its segment
    (within ``ray_param`` of the segment's length at its ends); rays parallel
    to a wall do not hit it.  Only the cells along the ray to ``reach``
    (grown by ``pad``) are looked at: a wall the ray meets there is listed in
    the cell of the meeting point.

    Parameters
    ----------
    o, d : (n, 2) float
        Ray origins (metres) and unit directions.
    reach : (n,) float
        How far to look along each ray, metres.
    pad : float
        Growth of the cells' corridor, metres.
    ray_param : float
        Relative slack at the segments' ends.
    a, b : (m, 2) float
        Edge end points, metres.
    grid : EdgeGrid
        The grid of the same edges.

    Returns
    -------
    distance : (n,) float
        Metres, ``inf`` where no wall is hit within the reach.
    edge : (n,) int64
        The wall hit first, -1 where none.
    """
    return _core.ray_first_hits(o, d, reach, pad, ray_param, a, b, grid)


def hit_path_edges(
    periodic: bool,
    geo: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    gx: float,
    gy: float,
    margin: float,
    a: np.ndarray,
    b: np.ndarray,
    grid: EdgeGrid,
) -> tuple[np.ndarray, np.ndarray]:
    """(piece, edge) pairs whose bounding boxes meet: the path of a beam's hit point over the piece, and the edge.

    The path's axis-aligned box is exact (the ends and the angles where a
    coordinate is extreme, as in :func:`rangeloc.hazmat.trig.form_extent`),
    grown by ``margin``; boxes meet inclusively, as in an STR-tree query.

    Parameters
    ----------
    periodic, geo, lo, hi
        Pieces as in :func:`rangeloc.hazmat.blocking.trim_blocked`.
    gx, gy : float
        The beam's body-frame hit point, metres.
    margin : float
        Growth of the path boxes, metres.
    a, b : (m, 2) float
        Edge end points, metres.
    grid : EdgeGrid
        The grid of the same edges.

    Returns
    -------
    piece, edge : (k,) int64
        Sorted by piece, then edge.
    """
    return _core.hit_path_edges(periodic, geo, lo, hi, gx, gy, margin, a, b, grid)
