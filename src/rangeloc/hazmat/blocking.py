"""Step 4 of the solver: the parts of each candidate piece where no edge blocks a ray.

A piece's beam is the segment from its origin O to its hit point H; over an
arc piece both move on ellipses, ``F(t) = F0 + cos t F1 + sin t F2`` (t the
heading), over a segment piece on lines, ``F(s) = F0 + s F1``.  An edge
``[a, b]`` can change its blocking status only at four orientation events:
a or b crossing the beam's line (degree 2 in theta: a root isolation of
:mod:`.roots`), O or H crossing the edge's line (degree 1); linear in s for
segments.  Between consecutive events the status is constant and decided by
the exact test :func:`segments_block_rows` at the midpoint; blocked stretches
merge into runs.

Per (sub-)piece -- arc pieces are cut into sub-pieces of at most
``max_span`` radians, which sweep thin regions -- and beam: the rays sweep a
region inside an oriented box aligned with the ray at mid-piece (exact
extents, grown by ``margin``); only edges meeting it can block, found on
the :class:`~rangeloc.hazmat.grid.EdgeGrid`.  An edge can change status only
if one of its vertices is in the box or it meets the origin's or the hit
point's path box.  So:

1. every edge along the mid-piece ray is tested once; a piece blocked there
   by an edge that cannot change status, or by one whose exact blocked runs
   cover it (within ``tolerance.COVER_REL``), is dead;
2. the other pieces get the exact blocked runs of all their status-changing
   edges, and keep what no edge blocks (parts longer than
   ``tolerance.MIN_PIECE``).

Edges behind the line of the wall a ray hits never block it (the open ray
reaches that wall from its free side) and need no runs, when the ray's
incidence keeps it clear of the line by more than the rounding of the
edge's end points' heights.
"""

from __future__ import annotations

import numpy as np

from . import _core
from .grid import EdgeGrid


def trim_blocked(
    periodic: bool,
    geo: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    hit_edges: np.ndarray,
    max_span: float,
    s_body: np.ndarray,
    g_body: np.ndarray,
    angles: np.ndarray,
    beams: np.ndarray,
    ea: np.ndarray,
    eb: np.ndarray,
    en: np.ndarray,
    ec: np.ndarray,
    grid: EdgeGrid,
    margin: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int, int]:
    """The parts of each piece where no edge blocks any of ``beams``.

    Parameters
    ----------
    periodic : bool
        Arc pieces (parameter: heading, radians) or segment pieces (metres).
    geo : (m, 6) float
        Arcs: center, u, v; segments: p0, tau, theta, 0 (metres, radians).
    lo, hi : (m,) float
        Each piece's parameter range.
    hit_edges : (m, K) int64
        The wall each beam hits on each piece, -1 where not known.
    max_span : float
        Longest sub-piece of an arc, radians.
    s_body, g_body : (K, 2) float
        Each beam's body-frame origin and hit point, metres.
    angles : (K,) float
        Each beam's body-frame direction, radians.
    beams : (nb,) int64
        The beams to check, the likeliest to be blocked first.
    ea, eb, en : (n_edges, 2) float
        Edge end points (metres) and unit normals.
    ec : (n_edges,) float
        Edge line offsets ``en . x`` (metres).
    grid : EdgeGrid
        The grid of the same edges.
    margin : float
        Growth of the candidate boxes, metres.

    Returns
    -------
    row, lo, hi : (k,) arrays
        The kept intervals, sorted by row then lo (touching parts of one
        piece joined).
    candidate_rows, event_rows, subpieces : int
        Work counters.
    """
    return _core.trim_blocked(periodic, geo, lo, hi, hit_edges, max_span, s_body, g_body, angles, beams, ea, eb, en, ec, grid, margin)


def segments_block_rows(o: np.ndarray, h: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Whether each open segment (o, h) meets the closed segment [q1, q2] (the exact midpoint test).

    The hit end absorbs rounding (``tolerance.RAY_PARAM`` of the ray's length,
    or ``tolerance.DIRECTION_ULPS`` ulps of the coordinates): a ray's own wall,
    and walls meeting it at the hit point, never block it.  The origin end
    does not: a blocker there means the origin is on a wall.  A collinear
    blocker (``tolerance.COLLINEAR``) blocks when it overlaps the ray's
    interior.

    Parameters
    ----------
    o, h, q1, q2 : (n, 2) float
        Ray origins and hit points, blocker end points (metres).

    Returns
    -------
    (n,) bool
    """
    return _core.segments_block_rows(*(np.ascontiguousarray(x, dtype=float) for x in (o, h, q1, q2)))


def blocked_runs_rows(
    periodic: bool,
    geo: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    ea: np.ndarray,
    eb: np.ndarray,
    en: np.ndarray,
    ec: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact blocked runs of piece r's beam by edge r, row by row (the kernel of step 2 above).

    Parameters
    ----------
    periodic, geo, lo, hi
        One piece per row, as in :func:`trim_blocked`.
    s, g : (2,) float
        The beam's body-frame origin and hit point, metres.
    ea, eb, en : (n, 2) float
        One edge per row: end points (metres), unit normal.
    ec : (n,) float
        Its line offset (metres).

    Returns
    -------
    row, lo, hi : (k,) arrays
        The blocked runs, by row.
    """
    return _core.blocked_runs_rows(
        bool(periodic), geo, lo, hi, float(s[0]), float(s[1]), float(g[0]), float(g[1]),
        *(np.ascontiguousarray(x, dtype=float) for x in (ea, eb, en, ec)),
    )  # fmt: skip
