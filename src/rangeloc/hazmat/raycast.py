"""Ray casting against wall segments, vectorised.

A ray stops at its first boundary point: touching an edge's end point
(a vertex) counts as a hit.
"""

from __future__ import annotations

import numpy as np

from .. import tolerance as tol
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
        hit = (np.abs(denom) > 0) & (t > 0) & (u >= -slack) & (u <= 1 + slack)
        # Rays collinear with an edge hit its nearer end point (if ahead).
        coll = (denom == 0) & (np.abs(cross2(w, d)) <= 1e-15 * (np.abs(w).sum(-1) + 1))
        if coll.any():
            ta = np.einsum("ijk,ijk->ij", w, np.broadcast_to(d, w.shape))
            tb = np.einsum("ijk,ijk->ij", (b[None] - o), np.broadcast_to(d, w.shape))
            near = np.where((ta > 0) & ((tb <= 0) | (ta < tb)), ta, np.where(tb > 0, tb, np.inf))
            near = np.where((ta <= 0) & (tb >= 0), 0.0, near)
            t = np.where(coll, near, t)
            hit = hit | (coll & np.isfinite(near))
        t = np.where(hit & (t > 0), t, np.inf)
        k = np.argmin(t, axis=1)
        dist[s : s + step] = t[np.arange(len(k)), k]
        edge[s : s + step] = np.where(np.isfinite(dist[s : s + step]), k, -1)
    return dist, edge


def segments_block(o: np.ndarray, h: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Whether the open segment (o, h) meets the closed segment [q1, q2], row by row.

    The open ends absorb rounding: an intersection within ``RAY_PARAM`` (relative)
    of o or h does not count, so a ray's own wall, and walls meeting it at the hit
    point, never block it.
    """
    d = h - o
    e = q2 - q1
    denom = cross2(d, e)
    w = q1 - o
    with np.errstate(divide="ignore", invalid="ignore"):
        u = cross2(w, e) / denom  # along (o, h)
        s = cross2(w, d) / denom  # along [q1, q2]
    slack = tol.RAY_PARAM
    crossing = (denom != 0) & (u > slack) & (u < 1 - slack) & (s >= -slack) & (s <= 1 + slack)
    # Collinear overlap: the blocker lies on the ray's line and overlaps its interior.
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    coll = np.abs(cross2(w, d)) <= 1e-12 * np.sqrt(dd) * (np.hypot(*w.T) + np.sqrt(dd))
    coll &= np.abs(denom) <= 1e-12 * np.sqrt(dd) * np.hypot(*e.T)
    if coll.any():
        t1 = np.einsum("ij,ij->i", w, d) / dd
        t2 = np.einsum("ij,ij->i", q2 - o, d) / dd
        lo = np.minimum(t1, t2)
        hi = np.maximum(t1, t2)
        crossing |= coll & (hi > slack) & (lo < 1 - slack)
    return crossing
