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
