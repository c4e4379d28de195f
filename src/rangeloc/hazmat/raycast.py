"""Ray casting against wall segments: the first wall along each ray.

A ray stops at its first boundary point: touching an edge's end point
(a vertex) counts as a hit.  :func:`first_hits` casts every ray at every edge
(vectorised numpy: :func:`rangeloc.simulate` and the references of the
tests), :func:`first_hits_near` only at the edges within a reach of the
origins (the same formula, for rays known to stop within it: witnesses);
:func:`ray_first_hits` (compiled, ``raycast.cpp``) looks only at the edges
listed in the grid cells along each ray, which is how the solver
verifies the candidate poses of three or more readings.
:func:`hit_path_edges` finds, for that search, the edges near the path a
beam's hit point sweeps over each candidate piece.
"""

from __future__ import annotations

import numpy as np
import shapely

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
    # Rows per block so that a block holds about `chunk * 256` ray-edge pairs.
    step = max(1, chunk * 256 // max(1, len(a)))
    for s in range(0, n, step):
        t = _ray_edge_params(origins[s : s + step][:, None, :], directions[s : s + step][:, None, :], a[None], b[None])
        k = np.argmin(t, axis=1)
        dist[s : s + step] = t[np.arange(len(k)), k]
        edge[s : s + step] = np.where(np.isfinite(dist[s : s + step]), k, -1)
    return dist, edge


def _ray_edge_params(o: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance along each ray o + t d to edge [a, b] (arrays broadcasting to (..., 2)), ``inf`` where it misses.

    The one formula of :func:`first_hits` and :func:`first_hits_near`: a hit
    at t > 0 where the ray's line crosses the segment (within ``RAY_PARAM``
    of its length at the ends); a wall parallel to the ray (within
    ``COLLINEAR``) is hit only if on its line, at its nearer end ahead (at 0
    if the origin is on it): the crossing formula would divide rounding by
    rounding there.
    """
    e = b - a
    denom = cross2(d, e)
    w = a - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross2(w, e) / denom
        u = cross2(w, d) / denom
    slack = tol.RAY_PARAM
    length = np.abs(e).sum(-1)
    par = np.abs(denom) <= tol.COLLINEAR * length
    hit = ~par & (t > 0) & (u >= -slack) & (u <= 1 + slack)
    coll = par & (np.abs(cross2(w, d)) <= tol.COLLINEAR * (np.abs(w).sum(-1) + length))
    if coll.any():
        ta = np.einsum("...k,...k->...", w, np.broadcast_to(d, w.shape))
        tb = np.einsum("...k,...k->...", (b - o), np.broadcast_to(d, w.shape))
        near = np.where((ta > 0) == (tb > 0), np.minimum(ta, tb), 0.0)
        coll &= near >= 0
        t = np.where(coll, near, t)
        hit = hit | coll
    return np.where(hit, t, np.inf)


def first_hits_near(
    origins: np.ndarray, directions: np.ndarray, a: np.ndarray, b: np.ndarray, reach: float, tree, chunk: int = 4096
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`first_hits` wherever the first hit is within ``reach``, looking only at the edges that near.

    Parameters
    ----------
    origins, directions : (n, 2)
        Ray origins (metres) and unit directions.
    a, b : (m, 2)
        Edge end points (metres).
    reach : float
        Metres.  Where :func:`first_hits` finds a hit at distance ``t <=
        reach`` this returns the same distance and edge; elsewhere a distance
        above ``reach`` (``inf`` or the first hit among the nearby edges).
    tree : shapely.STRtree
        The edges as line strings, tree index = edge index
        (:attr:`rangeloc.Workspace.edge_tree`).
    chunk : int
        Ray-edge pairs are computed ``64 * chunk`` at a time (memory).

    Returns
    -------
    distance : (n,) float, edge : (n,) int (-1 where none).

    Notes
    -----
    A hit at distance t lies within ``RAY_PARAM`` of the edge's length of
    its segment (or, for a wall along the ray, ``COLLINEAR`` of it off its
    end), so every edge hit within ``reach`` is within ``1.01 reach +
    RAY_PARAM * longest edge`` (and the collinear slack, grown by
    ``BOX_MARGIN``) of the origin: those are the edges looked at, with the
    formula of :func:`first_hits` (ties to the lower edge index, as its
    argmin).
    """
    origins = np.atleast_2d(np.asarray(origins, dtype=float))
    directions = np.atleast_2d(np.asarray(directions, dtype=float))
    n = len(origins)
    dist = np.full(n, np.inf)
    edge = np.full(n, -1, dtype=np.int64)
    if n == 0 or len(a) == 0:
        return dist, edge
    longest = float(np.abs(b - a).sum(-1).max())
    # 1 % over the reach: a distance computed for a ray within COLLINEAR of
    # parallel to a wall is off by far less (rounding over a sine >= 1e-12)
    grow = 1.01 * float(reach) + (tol.RAY_PARAM + 4.0 * tol.COLLINEAR) * longest
    grow += tol.BOX_MARGIN * (1.0 + grow + float(np.abs(origins).max()))
    ri, ei = tree.query(shapely.points(origins), predicate="dwithin", distance=grow)
    if len(ri) == 0:
        return dist, edge
    # in slices of pairs: the formula's temporaries stay small however long the reach
    t = np.empty(len(ri))
    for s in range(0, len(ri), chunk * 64):
        r, e = ri[s : s + chunk * 64], ei[s : s + chunk * 64]
        t[s : s + chunk * 64] = _ray_edge_params(origins[r], directions[r], a[e], b[e])
    order = np.lexsort((ei, t, ri))  # by ray, then distance, then edge
    ri, ei, t = ri[order], ei[order], t[order]
    first = np.flatnonzero(np.concatenate([[True], ri[1:] != ri[:-1]]))
    dist[ri[first]] = t[first]
    edge[ri[first]] = np.where(np.isfinite(t[first]), ei[first], -1)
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
